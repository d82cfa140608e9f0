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
