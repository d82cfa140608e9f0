"""The vessel-following trial for ``lerobot-eval`` (``--env.type=sher``).

lerobot's rollout turns a gym observation dict into policy inputs by key: ``environment_state``
-> ``observation.environment_state``, any other key ``k`` -> ``observation.k``. So the wrapper
below names each of sherlearn's observation features without its ``observation.`` prefix, and a
policy sees exactly the keys of a sherlearn dataset (``observation.state``,
``observation.sclera_force``, ..., ``observation.environment_state``: the sclera force again,
which lerobot's ACT and diffusion take as their ENV input; sherlearn.features)::

    policy -> action (B, 12) -> VesselFollowingEnv.step: SafetyLayer -> SafeCommand -> SimPair
    obs {"observation.state": ..} -> {"state": .., "sclera_force": .., "environment_state": ..}

``info["is_success"]`` is the trial's success (what lerobot-eval counts).
"""

from __future__ import annotations

import logging
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.configs import FeatureType, PolicyFeature
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import ACTION_FEATURE, ENV_STATE_KEY, OBSERVATION_FEATURES
from sherlearn.params import CONTROL_RATE_HZ

log = logging.getLogger(__name__)
F32 = np.float32
ENV_ID = "sherlearn/VesselFollowing-v0"
CONTROL_HZ = CONTROL_RATE_HZ


def env_key(feature_key: str) -> str:
    return feature_key.removeprefix("observation.")


def policy_features() -> tuple[dict[str, PolicyFeature], dict[str, str]]:
    """EnvConfig's ``features`` (keyed as the wrapped env names them) and ``features_map``."""
    features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_FEATURE.dim,))}
    fmap = {"action": "action"}
    for f in OBSERVATION_FEATURES:
        k = env_key(f.key)
        kind = FeatureType.ENV if f.key == ENV_STATE_KEY else FeatureType.STATE
        features[k] = PolicyFeature(type=kind, shape=(f.dim,))
        fmap[k] = f.key
    return features, fmap


class LerobotView(gym.Wrapper[Any, Any, Any, Any]):
    """VesselFollowingEnv as lerobot-eval reads it (keys, ``is_success``, task text, frames)."""

    def __init__(self, env: gym.Env[Any, Any], max_episode_steps: int) -> None:
        super().__init__(env)
        spaces: dict[str, gym.Space[Any]] = {
            env_key(f.key): gym.spaces.Box(-np.inf, np.inf, (f.dim,), dtype=F32)
            for f in OBSERVATION_FEATURES}
        self.observation_space = gym.spaces.Dict(spaces)
        self._max_episode_steps = max_episode_steps
        self._render_failed = False

    def _obs(self, obs: dict[str, NDArray[np.float32]]) -> dict[str, NDArray[np.float32]]:
        return {env_key(k): v for k, v in obs.items()}

    def reset(self, **kwargs: Any) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._obs(obs), self._info(info)

    def step(self, action: NDArray[np.floating]) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._obs(obs), float(reward), bool(terminated), bool(truncated), self._info(info)

    @staticmethod
    def _info(info: dict[str, Any]) -> dict[str, Any]:
        # only what a vector env can stack: lerobot reads is_success
        return {"is_success": bool(info.get("success", False)),
                "time_s": float(info.get("time_s", 0.0))}

    @property
    def task_description(self) -> str:
        return str(getattr(self.env.unwrapped, "task_text", ""))

    @property
    def task(self) -> str:
        return self.task_description

    def render(self) -> NDArray[np.uint8]:
        """The microscope camera (MuJoCo offscreen: ``MUJOCO_GL=egl`` on a headless machine);
        a black frame, with one warning, where no OpenGL context can be made."""
        h, w = getattr(self.env.unwrapped, "_size", (128, 128))
        if not self._render_failed:
            try:
                frame = self.env.render()
                if frame is not None:
                    return np.asarray(frame, dtype=np.uint8)
            except Exception as err:  # noqa: BLE001 - videos are optional; the rollout is not
                log.warning("no video frames (%s); on a headless machine set MUJOCO_GL=egl", err)
            self._render_failed = True
        return np.zeros((h, w, 3), dtype=np.uint8)


def make_lerobot_env(safety: str, episode_length: int, fps: int, width: int, height: int,
                     render: bool) -> LerobotView:
    """One trial environment as lerobot-eval reads it, built by
    :func:`sherlearn.env.factory.make_env` (what ``gym.make(ENV_ID)`` builds, with gymnasium's
    reset-before-step guard)."""
    if fps != CONTROL_HZ:
        raise ConfigError(f"--env.fps must be {CONTROL_HZ} (the SHER control rate), got {fps}")
    if episode_length < 1:
        raise ConfigError(f"--env.episode_length must be >= 1 step, got {episode_length}")
    from sherlearn.env.factory import EnvConfig, make_env

    env = make_env(EnvConfig(safety=safety, time_limit_s=episode_length / fps,
                             render_mode="rgb_array" if render else None, width=width,
                             height=height))
    return LerobotView(gym.wrappers.OrderEnforcing(env), episode_length)


def create_envs(cfg: Any, n_envs: int, use_async_envs: bool = False
                ) -> dict[str, dict[int, gym.vector.VectorEnv[Any, Any, Any]]]:
    """``EnvConfig.create_envs`` for the SHER trial: {"sher": {0: VectorEnv}}."""
    def one() -> LerobotView:
        return make_lerobot_env(cfg.safety, cfg.episode_length, cfg.fps, cfg.observation_width,
                                cfg.observation_height, cfg.render)

    one()  # fail here, in the caller, on a bad config
    kwargs: dict[str, Any] = {}
    try:
        from gymnasium.vector import AutoresetMode

        kwargs["autoreset_mode"] = AutoresetMode.SAME_STEP
    except ImportError:  # gymnasium < 1.1
        pass
    vec: gym.vector.VectorEnv[Any, Any, Any]
    if use_async_envs and n_envs > 1:
        vec = gym.vector.AsyncVectorEnv([one] * n_envs, context="forkserver", **kwargs)
    else:
        vec = gym.vector.SyncVectorEnv([one] * n_envs, **kwargs)
    return {cfg.type: {0: vec}}
