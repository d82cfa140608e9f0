"""Conventions a gymnasium / stable-baselines3 user relies on: ``import sherlearn`` registers
the environment id (and stays light), and SB3's ``MultiInputPolicy`` trains on it through
``sherlearn.env.DotFreeKeys``."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

ENV_ID = "sherlearn/VesselFollowing-v0"


def _python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("first", ["sherlearn", "gymnasium"])
def test_import_sherlearn_registers_the_id(first: str) -> None:
    second = "gymnasium" if first == "sherlearn" else "sherlearn"
    heavy = ("gymnasium", "numpy", "torch", "mujoco", "lerobot") if first == "sherlearn" else ()
    proc = _python(
        f"import sys, {first}\n"
        f"loaded = [m for m in {heavy!r} if m in sys.modules]\n"
        "assert not loaded, f'import sherlearn loaded {loaded}'\n"
        f"import {second}\n"
        "import gymnasium as gym\n"
        f"spec = gym.spec({ENV_ID!r})\n"
        "assert spec.entry_point == 'sherlearn.env.factory:gym_entry', spec\n"
        "assert 'sherlearn.env.factory' not in sys.modules  # registered by its name only\n")
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_dot_free_keys_are_the_same_observation() -> None:
    import sherlearn  # noqa: F401
    from sherlearn.env import DotFreeKeys

    env = DotFreeKeys(gym.make(ENV_ID, time_limit_s=0.2))
    obs, _ = env.reset(seed=0)
    inner = env.unwrapped._observation(env.unwrapped.loop.observation)
    assert set(obs) == {k.replace(".", "_") for k in inner}
    assert not any("." in k for k in obs) and set(obs) == set(env.observation_space.spaces)
    for key, val in inner.items():
        np.testing.assert_array_equal(obs[key.replace(".", "_")], val)
    assert env.observation_space.contains(obs)


def test_sb3_multiinputpolicy_learns_on_it() -> None:
    from stable_baselines3 import PPO

    import sherlearn  # noqa: F401
    from sherlearn.env import DotFreeKeys

    env = DotFreeKeys(gym.make(ENV_ID, time_limit_s=0.5))
    model = PPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0,
                device="cpu", policy_kwargs={"net_arch": [16]})
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    assert any(not np.allclose(a.numpy(), b.detach().numpy())
               for a, b in zip(before, model.policy.parameters(), strict=True))
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (12,) and np.all(np.isfinite(action))
