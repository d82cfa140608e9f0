"""Camera inputs at run time: a policy trained on a camera feature (``train --images``) gets
that camera's frame, at the size it was trained on, each time it is asked to act.

    runner: before_step(env) -> CameraInput keeps the env's vision step and robot backend
            policy(obs) -> the frame, uint8 (H, W, 3) -> obs["observation.images.<camera>"]
            -> the policy

The frame is what ``record --video`` stored for the same observation: the environment's vision
step's latest frame (:attr:`sherlearn.env.vision.VisionStep.frame`, v1: 128x128 at 25 Hz, held
between camera frames) where it has the trained size, so nothing is rendered twice; otherwise
``backend.render(camera, H, W)`` (the simulated pair's offscreen renderer, the real pair's
camera topic; a vision step of another size makes the simulated pair rebuild its one renderer
on each call: record and train at the vision step's size). It is taken only when the policy is
asked (inside :class:`~sherlearn.policies.policy.AtRate`: at its training rate), after the
observation it goes with (the runner's ``before_step`` comes after the observation, before
the action). An observation that already holds the key is passed as it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

CAMERA_PREFIX = "observation.images."
VISION_CAMERA_KEY = CAMERA_PREFIX + "microscope"  # the camera the vision step renders


def camera_inputs(policy: Any) -> dict[str, tuple[int, int]]:
    """The camera features ``policy`` reads: key -> (height, width) of its frames."""
    out = {}
    for key, spec in (getattr(policy, "inputs", None) or {}).items():
        if key.startswith(CAMERA_PREFIX):
            out[key] = (int(spec.shape[0]), int(spec.shape[1]))
    return out


class CameraInput:
    """``policy`` with its camera features rendered into the observation when it is asked.

    Args:
        policy: reads ``cameras`` (and whatever else) from the observation dict.
        cameras: key (``observation.images.<camera name>``) -> (height, width) [px].
    """

    def __init__(self, policy: Any, cameras: Mapping[str, tuple[int, int]]) -> None:
        self.policy = policy
        self.cameras = dict(cameras)
        self._backend: Any = None
        self._vision: Any = None  # the env's vision step (its latest frame), if it has one

    def before_step(self, env: Any) -> None:
        """The runner's hook: where the frames come from (the env's robot backend)."""
        inner_env = getattr(env, "unwrapped", env)
        backend = getattr(inner_env, "backend", None)
        self._vision = getattr(inner_env, "vision", None)
        if not callable(getattr(backend, "render", None)):
            raise ConfigError(f"policy {getattr(self.policy, 'path', '')} reads the camera "
                              f"({', '.join(self.cameras)}), but the robot backend "
                              f"{type(backend).__name__} renders no camera image")
        self._backend = backend
        inner = getattr(self.policy, "before_step", None)
        if callable(inner):
            inner(env)

    def reset(self) -> None:
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    def frame(self, key: str) -> NDArray[np.uint8]:
        """The camera's frame now, (H, W, 3) uint8."""
        if self._backend is None:
            raise ConfigError(f"policy {getattr(self.policy, 'path', '')} reads {key}: run it "
                              "through sherlearn's episode runner, whose before_step hook gives "
                              "it the environment's camera")
        h, w = self.cameras[key]
        held = getattr(self._vision, "frame", None) if key == VISION_CAMERA_KEY else None
        if held is not None and tuple(np.shape(held)) == (h, w, 3):
            img = np.asarray(held, dtype=np.uint8)  # the frame the recorder stored
        else:
            img = np.asarray(self._backend.render(key[len(CAMERA_PREFIX):], h, w),
                             dtype=np.uint8)
        if img.shape != (h, w, 3):
            raise ConfigError(f"camera {key} gave a {img.shape} frame; the policy was trained "
                              f"on ({h}, {w}, 3)")
        return img

    def __call__(self, observation: Mapping[str, NDArray[np.floating]]) -> NDArray[np.float32]:
        obs: dict[str, NDArray[Any]] = dict(observation)
        for key in self.cameras:
            if key not in obs:
                obs[key] = self.frame(key)
        return np.asarray(self.policy(obs), dtype=np.float32)

    def __getattr__(self, name: str) -> Any:  # kind, inputs, config, path, fps
        if name == "policy":  # not yet set (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)


def with_cameras(policy: Any) -> Any:
    """``policy`` wrapped in :class:`CameraInput` when it reads a camera; else unchanged."""
    cameras = camera_inputs(policy)
    return CameraInput(policy, cameras) if cameras else policy
