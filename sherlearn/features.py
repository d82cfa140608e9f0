"""The data contract: observation keys, dataset features, their element names and units.

One place for the names that the environment, the recorder, the trainer, the importer and the
report share. SI units inside (m, s, N, rad); the unit is part of each element name's doc here.

All features are float32 vectors (lerobot's writer takes float32 only). A frame of the dataset
holds every key of :data:`FEATURES`; the environment's observation holds the
``observation.*`` keys.

How lerobot reads them (``lerobot.utils.feature_utils.dataset_to_policy_features``): the key
``observation.environment_state`` is its ENV input, every other ``observation.*`` key a STATE
input (ACT and diffusion use only ``observation.state`` of those), ``action`` its ACTION, and
``safety.*`` nothing. ACT and diffusion refuse a state-only input set without an ENV input, so
the sclera force is stored twice: under sherlearn's name ``observation.sclera_force`` (what
sherlearn's trainer, metrics and reports read; datasets from before ``environment_state`` have
only this one and stay readable) and as :data:`ENV_STATE_KEY`, the same four numbers
(:attr:`Feature.copy_of`), so that ``lerobot-train --policy.type=act|diffusion`` runs on a
default recording unchanged. (lerobot's ACT and diffusion leave an ENV input unnormalised by
default; sherlearn's trainer normalises it as the state. For the same with lerobot-train pass
``--policy.normalization_mapping='{"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV":
"MEAN_STD", "ACTION": "MEAN_STD"}'``, MIN_MAX for diffusion's.)

Keys with dots are lerobot's convention; torch module names cannot hold dots (SB3's
``MultiInputPolicy``), so :func:`dot_free` gives the names the gymnasium wrapper
``sherlearn.env.DotFreeKeys`` uses: ``observation.sclera_force`` -> ``observation_sclera_force``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

ARM_AXES = ("x", "y")
JOINTS = ("x", "y", "z", "yaw", "pitch")
TWIST = ("vx", "vy", "vz", "wx", "wy", "wz")


def _per_arm(names: tuple[str, ...]) -> list[str]:
    return [f"{arm}_{n}" for arm in ("right", "left") for n in names]


@dataclass(frozen=True)
class Feature:
    key: str
    names: tuple[str, ...]
    unit: str
    doc: str
    copy_of: str | None = None  # the same values as this other feature (a name lerobot reads)

    @property
    def dim(self) -> int:
        return len(self.names)

    def lerobot(self) -> dict[str, object]:
        return {"dtype": "float32", "shape": (self.dim,), "names": list(self.names)}


STATE_NAMES: tuple[str, ...] = tuple(
    _per_arm(JOINTS)  # joint positions [m, m, m, rad, rad]
    + _per_arm(("tip_px", "tip_py", "tip_pz"))  # tool tip in the robot's base frame {S} [m]
    + _per_arm(("shaft_x", "shaft_y", "shaft_z"))  # unit shaft axis z_B in {S} [-]
    + _per_arm(("insertion_depth",))  # [m]
    + ["target_dx", "target_dy", "target_dz"]  # right arm's current target minus its tip, {S} [m]
    + ["target_is_pin", "trial_progress"]  # 1 while heading to a pin; waypoints done / total
    + _per_arm(("Fx", "Fy"))  # the FBG sclera force again (STATE_FORCE_NAMES) [N]
)
STATE_FORCE_NAMES: tuple[str, ...] = tuple(_per_arm(("Fx", "Fy")))
"""The sclera force inside ``observation.state``: the same four numbers as
``observation.sclera_force``, in its order, so that lerobot's tools that read only the state see
it: ``lerobot-dataset-viz`` plots it (its viewer and its Foxglove playback show
``observation.state`` and ``action`` only) and ``lerobot-train`` normalises it with the state (an
ENV input it leaves unnormalised by default). sherlearn's own learners read
``observation.sclera_force`` and leave these out of the state they compose
(:func:`sherlearn.policies.inputs.select_inputs`). Appended last, so every older element keeps its
index; datasets recorded before have the first :data:`LEGACY_STATE_DIM` elements only."""
LEGACY_STATE_DIM = len(STATE_NAMES) - len(STATE_FORCE_NAMES)
"""Length of ``observation.state`` in datasets and lerobot checkpoints from before the sclera
force was added to it (29): a prefix of today's state."""

OBSERVATION_FEATURES: tuple[Feature, ...] = (
    Feature("observation.state", STATE_NAMES, "mixed (see names)",
            "joints, tool tips, shaft axes, insertion depths, the right arm's task target, "
            "the sclera force (a copy of observation.sclera_force)"),
    Feature("observation.sclera_force", tuple(_per_arm(("Fx", "Fy"))), "N",
            "FBG sclera force the tool applies to the sclera, in the tool frame {B}"),
    Feature("observation.tip_force", tuple(_per_arm(("Ftx", "Fty", "Ftz"))), "N",
            "FBG tip force on the tool tip, in {B}"),
    Feature("observation.joint_velocity", tuple(_per_arm(tuple(f"{j}_vel" for j in JOINTS))),
            "m/s, rad/s", "measured joint velocities"),
    Feature("observation.tip_pose", tuple(_per_arm(("px", "py", "pz", "qw", "qx", "qy", "qz"))),
            "m, quaternion", "tool-tip frame {B} in the base frame {S}"),
    Feature("observation.handle_wrench", tuple(_per_arm(("fx", "fy", "fz", "tx", "ty", "tz"))),
            "N, N m", "handle force/torque sensor (cooperative mode; zero in teleoperation)"),
    Feature("observation.pedal", ("right_pedal", "left_pedal"), "0..1",
            "foot pedal press (cooperative: lowers the impedance)"),
    Feature("observation.environment_state", tuple(_per_arm(("Fx", "Fy"))), "N",
            "lerobot's environment-state input: observation.sclera_force, copied",
            copy_of="observation.sclera_force"),
)

PRIVILEGED_STATE_NAMES: tuple[str, ...] = (
    "target_dx", "target_dy", "target_dz", "target_is_pin", "trial_progress")
"""The simulator's waypoint in ``observation.state``: no real SHER pair has a sensor for it (NaN
on ``--robot ros``). Learned policies leave these out unless trained with ``--privileged``."""

VISION_NAMES: tuple[str, ...] = (
    "target_du", "target_dv", "target_seen", "pin_du", "pin_dv", "pin_seen",
    "tip_u", "tip_v", "to_pin", "vessels_done")
VISION_FEATURE = Feature(
    "observation.vision", VISION_NAMES, "image widths, 0/1, fraction",
    "microscope colour detector + task tracker (sherlearn.perception): the next vessel point and "
    "the current vessel's pin in the image relative to the right tool tip, whether each is seen, "
    "the tip's image position, heading to the pin (1) or back (0), vessels done / 4")
"""What a real pair's microscope gives the policy instead of the simulator's waypoint; present
where the environment runs its vision step (v1 by default), so not part of :data:`FEATURES`."""

ACTION_FEATURE = Feature("action", tuple(_per_arm(TWIST)), "m/s, rad/s",
                         "nominal body twist per arm in {B}, before the safety layer")

SAFETY_FEATURES: tuple[Feature, ...] = (
    Feature("safety.applied_joint_velocity",
            tuple(_per_arm(tuple(f"{j}_vel" for j in JOINTS))), "m/s, rad/s",
            "joint velocities the safety layer sent to the servos"),
    Feature("safety.applied_twist", tuple(_per_arm(TWIST)), "m/s, rad/s",
            "body twist of the applied joint velocities, J_SB(q) q_dot"),
    Feature("safety.afc_active", tuple(_per_arm(ARM_AXES)), "0/1",
            "AFC switching state Delta_i per axis (Algorithm 1)"),
    Feature("safety.desired_force", tuple(_per_arm(ARM_AXES)), "N",
            "AFC desired force trajectory f_di, Eq. (6)-(7); 0 where inactive"),
    Feature("safety.compliance", tuple(_per_arm(ARM_AXES)), "m/N",
            "AFC compliance estimate alpha_i, Eq. (9)"),
    Feature("safety.barrier_active", ("right", "left"), "0/1",
            "the sclera-force barrier constrained the optimizer"),
    Feature("safety.correction", ("right", "left"), "m/s (weighted)",
            "|W J (q_dot - q_dot_free)|: applied motion vs the nominal's unconstrained tracking"),
    Feature("safety.fault", ("right", "left"), "code",
            "0 ok; 1 bad command; 2 stale reading; 3 solver failure; 4 infeasible; "
            "5 guards relaxed"),
    Feature("safety.guards", ("right", "left"), "bitmask",
            "guards that bound the command: 1 sclera, 2 retina, 4 tip force, 8 near-retina "
            "speed, 16 insertion, 32 port acceleration (sherlearn.safety.guards.GUARD_NAMES)"),
    Feature("safety.retracting", ("right", "left"), "0/1",
            "the operator's named retract command was on (minimum insertion lifted)"),
)

FEATURES: tuple[Feature, ...] = OBSERVATION_FEATURES + (ACTION_FEATURE,) + SAFETY_FEATURES
FEATURE_BY_KEY = {f.key: f for f in FEATURES}
OPTIONAL: frozenset[str] = frozenset(
    [f.key for f in FEATURES if f.copy_of is not None] + ["safety.guards", "safety.retracting"])
"""Features added after datasets were recorded without them, derived from others or
report-only: ``record --resume`` goes on without them on such a dataset."""


SCLERA_FORCE_KEY = "observation.sclera_force"
ENV_STATE_KEY = "observation.environment_state"  # lerobot's OBS_ENV_STATE


def lerobot_features() -> dict[str, dict[str, object]]:
    """The ``features`` argument of ``LeRobotDataset.create`` (state only, no images)."""
    return {f.key: f.lerobot() for f in FEATURES}


STATE_FORCE_SLICE = slice(STATE_NAMES.index(STATE_FORCE_NAMES[0]), len(STATE_NAMES))


def state_index(name: str) -> int:
    return STATE_NAMES.index(name)


def fill_copies(frame: dict[str, Any]) -> dict[str, Any]:
    """``frame`` with every :attr:`Feature.copy_of` feature set from its source (in place;
    returned). For frames built feature by feature (importers) rather than by the robot's
    ``observation_dict``), and the state's sclera force (:data:`STATE_FORCE_NAMES`) from
    ``observation.sclera_force``."""
    for f in FEATURES:
        if f.copy_of is not None and f.copy_of in frame:
            frame[f.key] = frame[f.copy_of].copy()
    state, force = frame.get("observation.state"), frame.get(SCLERA_FORCE_KEY)
    if state is not None and force is not None and len(state) == len(STATE_NAMES):
        state = np.array(state, copy=True)
        state[STATE_FORCE_SLICE] = force
        frame["observation.state"] = state
    return frame


def dot_free(key: str) -> str:
    """``key`` with its dots as underscores (a torch module name; SB3's ``MultiInputPolicy``)."""
    return key.replace(".", "_")
