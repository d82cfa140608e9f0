"""The environment's contract: checkers, determinism, boundary validation, the safety seam."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import sherlearn.env  # noqa: F401 - registers the environment
from sherlearn.env import ENV_ID
from sherlearn.errors import InvalidActionError
from sherlearn.features import OBSERVATION_FEATURES, STATE_NAMES
from sherlearn.safety import Fault, PairReport


@pytest.fixture
def env():
    e = gym.make(ENV_ID, time_limit_s=2.0)
    yield e
    e.close()


def test_gymnasium_check_env(env) -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=True)


def test_sb3_check_env() -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SB3 recommends a [-1, 1] action space: a warning
        check_env(gym.make(ENV_ID, time_limit_s=1.0).unwrapped, warn=True)


def test_observation_contract(env) -> None:
    obs, info = env.reset(seed=0)
    assert set(obs) == {f.key for f in OBSERVATION_FEATURES}
    assert obs["observation.state"].shape == (len(STATE_NAMES),)
    assert obs["observation.sclera_force"].shape == (4,)
    assert all(v.dtype == np.float32 for v in obs.values())
    assert env.action_space.shape == (12,)
    assert "vessel_order" in info and len(info["vessel_order"]) == 4


def test_deterministic_under_seed(env) -> None:
    def run(seed: int) -> list[np.ndarray]:
        obs, _ = env.reset(seed=seed)
        out = [obs["observation.sclera_force"]]
        rng = np.random.default_rng(0)
        for _ in range(30):
            obs, *_ = env.step(env.action_space.sample() * 0 + rng.uniform(-1, 1, 12) * 1e-3)
            out.append(obs["observation.sclera_force"].copy())
        return out

    a, b, c = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


@pytest.mark.parametrize("bad", [np.zeros(11), np.zeros((2, 6)), np.zeros(13), "go"])
def test_wrong_action_shape_is_a_clear_error(env, bad) -> None:
    env.reset(seed=0)
    with pytest.raises(InvalidActionError, match=r"shape \(12,\)|numeric"):
        env.unwrapped.step(np.asarray(bad))


def test_non_finite_action_stops_that_arm_and_is_reported(env) -> None:
    env.reset(seed=0)
    act = np.zeros(12, dtype=np.float32)
    act[2] = np.nan
    act[6] = 0.005  # the left arm keeps moving
    _, _, _, _, info = env.unwrapped.step(act)
    report: PairReport = info["safety"]
    assert report.right.fault is Fault.BAD_COMMAND
    assert np.all(report.right.joint_velocity == 0.0)
    assert report.left.fault is Fault.OK and np.any(report.left.joint_velocity != 0.0)


def test_safety_mode_is_a_constructor_argument() -> None:
    for mode in ("barrier", "paper", "off"):
        e = gym.make(ENV_ID, safety=mode, time_limit_s=0.5).unwrapped
        assert e.safety.mode.value == mode
    with pytest.raises(ValueError, match="barrier, paper, off|barrier"):
        gym.make(ENV_ID, safety="none")


def test_time_limit_truncates() -> None:
    e = gym.make(ENV_ID, time_limit_s=0.2).unwrapped
    e.reset(seed=0)
    steps = 0
    for _ in range(20):
        *_, term, trunc, _ = e.step(np.zeros(12, dtype=np.float32))
        steps += 1
        if trunc:
            break
    assert trunc and not term and steps == 20


def test_task_version_is_a_config_field() -> None:
    from sherlearn.env.factory import EnvConfig, make_env
    from sherlearn.errors import ConfigError

    with pytest.raises(ConfigError, match="v0, v1"):
        EnvConfig(version="v2")
    assert EnvConfig().episode_s == 60.0 and EnvConfig(time_limit_s=5.0).episode_s == 5.0
    assert EnvConfig().plant() == EnvConfig(version="v0").plant()  # v0: AllParams()
    v1 = gym.make("sherlearn/VesselFollowing-v1").unwrapped
    try:
        assert v1.time_limit_s == EnvConfig(version="v1").episode_s > 60.0
        assert v1.sim.params.eye == EnvConfig(version="v1").plant().eye
        assert v1.sim.params.port.model == "surgical"
    finally:
        v1.close()
    v0 = make_env(time_limit_s=1.0)
    assert type(v0.task).__name__ == "SimTask"
    v0.close()
