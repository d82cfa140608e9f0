"""Camera inputs at run time: a policy trained on a camera feature (``train --images``) gets
that camera's frame, at the size it was trained on, each time it is asked to act.

    runner: before_step(env) -> CameraInput keeps the env's robot backend
            policy(obs) -> backend.render(camera, H, W) (uint8 (H, W, 3), as ``record --video``
            records it) -> obs["observation.images.<camera>"] -> the policy

The frame is rendered only when the policy is asked (inside :class:`~sherlearn.policies.policy.
AtRate`: at its training rate, not every tick), from the state the observation describes (the
runner's ``before_step`` comes after the observation and before the action). An observation
that already holds the key (an environment that publishes the camera) is passed as it is. The
sim renders with ``SimPair.render``; the real pair's backend renders from its camera topic.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

CAMERA_PREFIX = "observation.images."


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

    def before_step(self, env: Any) -> None:
        """The runner's hook: where the frames come from (the env's robot backend)."""
        backend = getattr(getattr(env, "unwrapped", env), "backend", None)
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
        img = np.asarray(self._backend.render(key[len(CAMERA_PREFIX):], h, w), dtype=np.uint8)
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
