"""Constant-twist agents for the eval tests (``_twist_agents:push`` as an eval spec): each
commands the same nominal twist every tick, so the safety layer's activity is known in sign.

    still   zero twist: nothing to guard
    push    the right tool slides sideways at 2 mm/s in {B}: into the sclera, the barrier binds
    insert  the right tool goes deeper at 5 mm/s: towards the retina, the retina guard binds
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


class ConstantTwist:
    def __init__(self, right: tuple[float, ...]) -> None:
        self.action = np.zeros(12, dtype=np.float32)
        self.action[:6] = right

    def reset(self) -> None:
        pass

    def __call__(self, observation: dict[str, NDArray[np.floating]]) -> NDArray[np.float32]:
        return self.action.copy()


def still() -> ConstantTwist:
    return ConstantTwist((0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def push() -> ConstantTwist:
    return ConstantTwist((0.002, 0.0, 0.0, 0.0, 0.0, 0.0))


def insert() -> ConstantTwist:
    return ConstantTwist((0.0, 0.0, 0.005, 0.0, 0.0, 0.0))
