"""Simulated surgeons for the in-silico version of the paper's four conditions.

``make_operator(mode, posture, seed)`` returns a policy-like object: ``op(obs) -> (12,)`` nominal
twist, ``op.reset()``, and ``op.before_step(env)``, which writes the hand's wrench and the foot
pedals into ``env.handle_wrench`` / ``env.pedal`` (pass it to ``run_episode(before_step=...)``
so the dataset sees them). Everything it yields is the nominal twist that the environment
passes through the safety layer.

One tick of an operator::

    observations --reaction delay--> what the surgeon sees (target, tool pose, eye)
      -> intention per hand: tip towards the trial's current target (right), hold or re-orient
         the eye (left), pivot about the port, imperfectly                       {B}
      + tremor (6-12 Hz, posture RMS)      + foot pedals (posture: wobble, lapses)
      BMAT: hand -> stylus of a PHANTOM-like device (workspace, clutching) -> BmatArm -> twist
      BMAC: hand -> wrench on the handle (env.handle_wrench) -> BmacArm admittance -> twist

The surgeon does not feel the sclera force (the handle sensor is not sensitive enough, and the
PHANTOM gives no force feedback here); a slow, delayed correction of what it sees (the eye's
deformation, ``force_gain_mps_per_n``) stands for that. Its pivot is imperfect: a fraction
``pivot_leak`` of the tip's lateral motion also moves the shaft at the port. That leak, the
reaction delay, clutch engagements and pedal lapses are what give the AFC work to do.

Posture profiles (paper, Section IV): ``sitting`` has an armrest (less tremor, a steadier pivot,
steady pedals); ``standing`` has more tremor (182 um, the value the paper cites), a longer
reaction, a poorer pivot and poorer pedal handling (the user balances on the heels to press two
pedals and sometimes lets one slip, mostly the left one). These are model inputs chosen to
match the paper's observations, so "standing is worse" is built in, not discovered.

Seeding: ``seed`` fixes the operator (its individual speed and pivot skill); episode ``k`` after
construction draws its tremor, pedal and re-orientation noise from ``(seed, k)``, so a study of
N trials is reproducible from the seed; ``reset(seed=...)`` restarts that count.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Literal

from sherlearn.errors import ConfigError
from sherlearn.params import CONTROL_DT_S
from sherlearn.teleop.operators.bmac import BmacOperator
from sherlearn.teleop.operators.bmat import BmatOperator
from sherlearn.teleop.operators.brain import SimulatedOperator
from sherlearn.teleop.operators.profiles import (
    CRUISE_MPS,
    MODES,
    POSTURES,
    PROFILES,
    SITTING,
    STANDING,
    PostureProfile,
)

__all__ = ["CRUISE_MPS", "MODES", "POSTURES", "PROFILES", "SITTING", "STANDING", "BmacOperator",
           "BmatOperator", "PostureProfile", "SimulatedOperator", "make_operator"]


def make_operator(mode: Literal["bmat", "bmac"] | str, posture: Literal["sitting", "standing"] | str,
                  seed: int, control_dt_s: float = CONTROL_DT_S, world: str = "v0", day: int = 0,
                  **profile_overrides: Any) -> BmatOperator | BmacOperator:
    """A simulated surgeon for one of the paper's four conditions.

    Args:
        mode: ``"bmat"`` (two PHANTOM-like devices) or ``"bmac"`` (hands on the handles).
        posture: ``"sitting"`` (armrest) or ``"standing"``.
        seed: the operator's seed (its skill and its per-trial noise).
        control_dt_s: the environment's control period [s].
        world: ``"v0"`` (the brain of the v0 datasets, default), ``"v1"`` (intentions like a
            human's, :mod:`~sherlearn.teleop.operators.human`) or ``"auto"`` (v1 on a v1 env).
        day: the paper's day of the trials (1-5; 0: from each trial's seed), v1 only.
        profile_overrides: fields of :class:`PostureProfile` to change (e.g. ``tremor_rms_m``).

    Returns:
        A policy: ``op(obs) -> (12,)``, ``op.reset()``, ``op.before_step(env)``.
    """
    if mode not in MODES:
        raise ConfigError(f"unknown teleoperation mode {mode!r}; choose one of: {', '.join(MODES)}")
    if posture not in PROFILES:
        raise ConfigError(f"unknown posture {posture!r}; choose one of: {', '.join(POSTURES)}")
    profile = PROFILES[posture]
    if profile_overrides:
        try:
            profile = replace(profile, **profile_overrides)
        except TypeError as err:
            raise ConfigError(f"unknown PostureProfile field in {sorted(profile_overrides)}: "
                              f"{err}") from None
    if mode == "bmat":
        return BmatOperator(profile, seed, control_dt_s=control_dt_s, world=world, day=day)
    return BmacOperator(profile, seed, control_dt_s=control_dt_s, world=world, day=day)
