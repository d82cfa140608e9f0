"""What the safety layer says it did: one arm's :class:`ArmReport` per tick, the pair's
:class:`PairReport` (and its ``safety.*`` dataset features), and the :class:`Fault` codes."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sherlearn.safety.guards import GUARD_NAMES

Array = NDArray[np.float64]


class Fault(enum.IntEnum):
    OK = 0
    BAD_COMMAND = 1
    STALE_FORCE = 2
    SOLVER_FAILURE = 3
    INFEASIBLE = 4
    GUARDS_RELAXED = 5
    """No motion certifies the next tick (the guard rows are infeasible together with the joint
    limits): the arm takes the motion that violates them least (soft rows, joint limits hard)
    instead of stopping, since a stopped arm is pushed further by the eye and the other arm."""


def _fields_equal(a: tuple[object, ...], b: object) -> bool:
    if type(a) is not type(b):
        return False
    assert isinstance(b, tuple)
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


class ArmReport(NamedTuple):
    """What one arm's safety layer decided at one tick."""

    fault: Fault
    message: str
    afc_active: tuple[bool, bool]
    desired_force_n: Array  # (2,)
    compliance_m_per_n: Array  # (2,)
    barrier_active: bool
    """The sclera-force guard bound the command (bit 0 of ``guards``)."""
    correction: float
    """|W J (q_dot - q_dot_free)| [m/s]: how far the applied motion is from the nominal one's
    unconstrained least-squares tracking (angular rows weighted as in the QP). Zero when AFC,
    barrier and limits all leave the command alone; the roll SHER cannot make does not count."""
    qp_status: str
    joint_velocity: Array  # (5,) what was sent
    applied_twist: Array  # (6,) J q_dot
    desired_twist: Array  # (6,) after Eq. (10)
    guards: int = 0
    """Bit i set: guard GUARD_NAMES[i] (sclera, retina, tip_force, near_retina_speed, depth)
    bound the command this tick."""
    retracting: bool = False
    """The operator's retract command was on (the minimum insertion lifted)."""

    def __eq__(self, other: object) -> bool:
        return _fields_equal(self, other)

    @property
    def intervened(self) -> bool:
        return bool(self.fault or any(self.afc_active) or self.guards
                    or self.correction > 1e-4)

    @property
    def guard_names(self) -> tuple[str, ...]:
        """The guards that bound the command this tick, by name."""
        return tuple(n for i, n in enumerate(GUARD_NAMES) if self.guards >> i & 1)


@dataclass(frozen=True)
class PairReport:
    right: ArmReport
    left: ArmReport

    def __getitem__(self, arm: str) -> ArmReport:
        return self.right if arm == "right" else self.left

    def features(self) -> dict[str, NDArray[np.float32]]:
        """The ``safety.*`` features of sherlearn.features, as float32 arrays."""
        r, lf = self.right, self.left
        f32 = np.float32

        def pair(a: Array, b: Array) -> NDArray[np.float32]:
            return np.concatenate([a, b]).astype(f32)

        return {
            "safety.applied_joint_velocity": pair(r.joint_velocity, lf.joint_velocity),
            "safety.applied_twist": pair(r.applied_twist, lf.applied_twist),
            "safety.afc_active": np.array([*r.afc_active, *lf.afc_active], dtype=f32),
            "safety.desired_force": pair(r.desired_force_n, lf.desired_force_n),
            "safety.compliance": pair(r.compliance_m_per_n, lf.compliance_m_per_n),
            "safety.barrier_active": np.array([r.barrier_active, lf.barrier_active], dtype=f32),
            "safety.correction": np.array([r.correction, lf.correction], dtype=f32),
            "safety.fault": np.array([int(r.fault), int(lf.fault)], dtype=f32),
            "safety.guards": np.array([r.guards, lf.guards], dtype=f32),
            "safety.retracting": np.array([r.retracting, lf.retracting], dtype=f32),
        }
