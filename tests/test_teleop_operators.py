"""Simulated surgeons: the make_operator API, seeding, clutching in a trial, a 4-condition smoke."""

import gymnasium as gym
import numpy as np
import pytest

import sherlearn.env  # noqa: F401
from sherlearn.env import ENV_ID
from sherlearn.errors import ConfigError
from sherlearn.robot.runner import run_episode
from sherlearn.teleop.operators import BmacOperator, BmatOperator, make_operator


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID).unwrapped
    yield e
    e.close()


def test_make_operator_api(env) -> None:
    assert isinstance(make_operator("bmat", "sitting", seed=0), BmatOperator)
    op = make_operator("bmac", "standing", seed=0)
    assert isinstance(op, BmacOperator)
    obs, _ = env.reset(seed=0)
    op.reset()
    op.before_step(env)
    a = op(obs)
    assert a.shape == (12,) and a.dtype == np.float32 and np.all(np.isfinite(a))
    with pytest.raises(ConfigError, match="bmat, bmac"):
        make_operator("joystick", "sitting", seed=0)
    with pytest.raises(ConfigError, match="sitting, standing"):
        make_operator("bmat", "kneeling", seed=0)
    with pytest.raises(ConfigError, match="PostureProfile"):
        make_operator("bmat", "sitting", seed=0, tremor_hz=3)


def _actions(env, mode, seed, n=150, posture="standing"):
    op = make_operator(mode, posture, seed=seed)
    obs, _ = env.reset(seed=5)
    op.reset()
    out = []
    for _ in range(n):
        op.before_step(env)
        obs = {**obs, "observation.handle_wrench": env.handle_wrench.copy(),
               "observation.pedal": env.pedal.copy()}
        a = op(obs)
        out.append(a)
        obs, *_ = env.step(a)
    return np.array(out)


@pytest.mark.parametrize("mode", ["bmat", "bmac"])
def test_seeded_per_operator(env, mode) -> None:
    a, b, c = _actions(env, mode, 3), _actions(env, mode, 3), _actions(env, mode, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_bmat_trial_clutches_and_a_clutched_arm_gets_no_twist(env) -> None:
    op = make_operator("bmat", "sitting", seed=11)
    rows = []
    tr = run_episode(env, op, seed=2, before_step=op.before_step,
                     on_frame=lambda f, i: rows.append((op.clutch_state["right"],
                                                        f["action"][:6].copy())))
    assert tr.success
    assert op.clutches >= 2  # the paper: several unclutch-reposition-clutch cycles per trial
    out = [a for s, a in rows if s != "engaged"]
    assert len(out) > 20 and all(np.all(a == 0.0) for a in out)


@pytest.mark.parametrize("mode,posture", [("bmac", "sitting"), ("bmac", "standing"),
                                          ("bmat", "sitting"), ("bmat", "standing")])
def test_four_conditions_smoke(env, mode, posture) -> None:
    """One seeded trial per condition (the 4 x 20 study: benchmarks/teleop_conditions.py)."""
    op = make_operator(mode, posture, seed=1000)
    tr = run_episode(env, op, seed=0, before_step=op.before_step)
    assert tr.success, (mode, posture, tr.pins_touched, tr.retina_contacts)
    f = np.asarray(tr.true_sclera_force)
    mag = np.hypot(f[:, [0, 2]], f[:, [1, 3]])
    assert mag.max() < 0.120  # the barrier keeps it under the 120 mN limit
    assert mag.mean() > 0.010  # the surgeon loads the sclera: the safety layer has work
    if mode == "bmac":
        assert np.abs(np.asarray(tr.handle_wrench)).max() > 0.1  # the hand's wrench is recorded


def test_v1_world_api() -> None:
    from sherlearn.agents import OperatorConfig, parse_agent
    from sherlearn.teleop.operators.brain import env_world
    from sherlearn.teleop.operators.human import trial_day

    with pytest.raises(ConfigError, match="v0, v1, auto"):
        make_operator("bmat", "sitting", seed=0, world="v2")
    assert make_operator("bmat", "sitting", seed=0)._human is None  # v0 by default
    assert parse_agent("operator:bmac:standing:3:v1") == OperatorConfig("bmac", "standing", 3, "v1")
    assert parse_agent("operator:bmat:sitting:v1").spec() == "operator:bmat:sitting:v1"
    assert [trial_day(10_000 + k, 0) for k in (0, 9, 10, 49)] == [1, 1, 2, 5]
    assert trial_day(7, 3) == 3

    class Task:
        def report(self) -> dict[str, str]:
            return {"version": "v1"}

    class Env:
        task = Task()

    assert env_world(Env()) == "v1" and env_world(object()) == "v0"
    # a worse day: the per-day draw moves the skill, the same day gives the same draw
    days = {}
    for day in (1, 2):
        op = make_operator("bmat", "sitting", seed=0, world="v1", day=day)
        op.reset(seed=5)
        days[day] = op._human.skill
    op = make_operator("bmat", "sitting", seed=0, world="v1", day=1)
    op.reset(seed=5)
    assert op._human.skill == days[1] != days[2]


@pytest.mark.parametrize("mode", ["bmat", "bmac"])
def test_v1_operator_turns_the_eye_and_loads_the_sclera(mode) -> None:
    """One v1 trial, paper mode: done in view, human-range forces, the AFC has work."""
    from sherlearn.env.factory import make_env

    env = make_env(safety="paper", version="v1")
    try:
        op = make_operator(mode, "sitting", seed=0, world="auto")
        op.reset(seed=10_001)
        tr = run_episode(env, op, seed=10_001, before_step=op.before_step)
        eye = env.unwrapped.task.report()["max_eye_rotation_rad"]
    finally:
        env.close()
    assert op._human is not None  # auto: the v1 brain on a v1 env
    assert tr.success, (tr.pins_touched, tr.retina_contacts)
    f = np.asarray(tr.sclera_force)
    mag = np.hypot(f[:, [0, 2]], f[:, [1, 3]])
    assert 0.020 < mag[:, 0].mean() < 0.080 and mag.max() > 0.100
    assert np.asarray(tr.afc_active).any()
    assert np.degrees(eye) > 8.0  # the hands turned the eye to bring the pins into view
