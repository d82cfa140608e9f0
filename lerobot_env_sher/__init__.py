"""lerobot plugin: the vessel-following trial for ``lerobot-eval`` (``--env.type=sher``).

lerobot imports this package on start (``register_third_party_plugins``), which registers the
config below. The code is in :mod:`sherlearn.lerobot_plugins.env`.
"""

from dataclasses import dataclass, field

from lerobot.configs import PolicyFeature
from lerobot.envs.configs import EnvConfig

from sherlearn.lerobot_plugins import env as _env
from sherlearn.safety import SafetyMode


@EnvConfig.register_subclass("sher")
@dataclass
class SherEnvConfig(EnvConfig):  # type: ignore[misc]
    """sherlearn/VesselFollowing-v0 with the safety layer in every step.

    Attributes:
        safety: barrier (default), paper or off.
        episode_length: steps before truncation (``fps`` per second of trial).
        render: microscope-camera frames for lerobot-eval's videos (``MUJOCO_GL=egl``).
    """

    task: str | None = "VesselFollowing-v0"
    fps: int = _env.CONTROL_HZ
    episode_length: int = 6000
    safety: str = "barrier"
    render: bool = True
    observation_width: int = 128
    observation_height: int = 128
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _env.policy_features()[0])
    features_map: dict[str, str] = field(default_factory=lambda: _env.policy_features()[1])

    def __post_init__(self) -> None:
        SafetyMode.parse(self.safety)

    @property
    def gym_kwargs(self) -> dict[str, object]:
        return {"safety": self.safety, "time_limit_s": self.episode_length / self.fps}

    def create_envs(self, n_envs: int, use_async_envs: bool = False):  # type: ignore[no-untyped-def]
        return _env.create_envs(self, n_envs, use_async_envs)


__all__ = ["SherEnvConfig"]
