"""The images of ``sherlearn record --video``: ``observation.images.microscope``.

Where the environment runs its vision step (:mod:`sherlearn.env.vision`, v1 by default) and the
video has the step's frame size (128x128 by default), the recorder stores the step's own frames
(:attr:`~sherlearn.env.vision.VisionStep.frame`): nothing is rendered twice, and the policy's
image is the frame its ``observation.vision`` came from (held between camera frames, as a real
camera's latest frame is). At another size the recorder renders the microscope with a renderer
of its own (the simulated pair keeps one renderer, which a second size would rebuild on every
call); without a vision step it asks the environment (``env.render()``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

FALLBACK_SIZE = (96, 96)
"""(height, width) [px] of the video where the environment has no vision step to follow."""
CAMERA = "microscope"


def vision_step(env: Any) -> Any:
    """The environment's vision step, or None."""
    return getattr(getattr(env, "unwrapped", env), "vision", None)


def default_size(env: Any) -> tuple[int, int]:
    """The video's size unless asked: the vision step's frame size, else :data:`FALLBACK_SIZE`."""
    step = vision_step(env)
    if step is None:
        return FALLBACK_SIZE
    return int(step.config.height), int(step.config.width)


class Microscope:
    """The microscope image of each dataset frame, ``size`` (height, width) [px], uint8 HWC."""

    def __init__(self, env: Any, size: tuple[int, int]) -> None:
        self.env, self.size = env, (int(size[0]), int(size[1]))
        step = vision_step(env)
        self.step = step if step is not None and default_size(env) == self.size else None
        self.own = step is not None and self.step is None  # a vision step of another size

    @property
    def source(self) -> str:
        """Where the images come from (for the docs and the tests)."""
        return "vision step" if self.step is not None else "own renderer" if self.own \
            else "env.render"

    def image(self) -> NDArray[np.uint8]:
        """The image of the environment's current observation."""
        try:
            if self.step is not None and self.step.frame is not None:
                img = self.step.frame.copy()  # the step's own array: the writer keeps a copy
            elif self.own:
                img = self._render()
            else:
                img = self.env.render()
        except Exception as err:  # noqa: BLE001 - GL context errors vary by platform
            raise ConfigError(f"--video: offscreen rendering failed ({err}); set MUJOCO_GL=egl "
                              "before anything imports mujoco") from None
        if img is None or tuple(np.shape(img)) != (*self.size, 3):
            raise ConfigError(f"--video: the microscope gave an image of shape "
                              f"{None if img is None else np.shape(img)}, not {(*self.size, 3)}")
        return np.ascontiguousarray(img, dtype=np.uint8)

    def _render(self) -> NDArray[np.uint8]:
        sim = getattr(self.env, "unwrapped", self.env).sim
        frame: NDArray[np.uint8] = sim.render(CAMERA, *self.size)  # its own renderer per size
        return frame

    def close(self) -> None:
        """Nothing of its own: the simulated pair holds (and closes) its renderers."""
