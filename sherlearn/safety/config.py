"""What a caller hands the safety layer: its mode and its settings (:class:`SafetyConfig`,
with the AFC's gains in :class:`~sherlearn.safety.afc.AfcConfig` and the barrier's guards in
:class:`~sherlearn.safety.guards.GuardConfig`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from sherlearn.errors import ConfigError
from sherlearn.safety.afc import AfcConfig
from sherlearn.safety.guards import GuardConfig


class SafetyMode(enum.StrEnum):
    PAPER = "paper"  # AFC + hybrid law + QP joint limits: exactly the paper
    BARRIER = "barrier"  # paper + sclera-force barrier (default)
    OFF = "off"  # QP joint limits only, for studies

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The modes' spellings, in declaration order: the choices of a ``--safety`` flag."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, value: str | SafetyMode) -> SafetyMode:
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(cls.names())
            raise ConfigError(f"unknown safety mode {value!r}; choose one of: {valid}") from None


@dataclass(frozen=True)
class SafetyConfig:
    """Settings of one arm's safety layer. Validated when built."""

    mode: SafetyMode = SafetyMode.BARRIER
    afc: AfcConfig = field(default_factory=AfcConfig)
    """The AFC's threshold and gains (paper and barrier modes)."""
    scaling: tuple[float, ...] = (1.0,) * 6
    """K = diag(kappa_1..kappa_6), Eq. (10). Identity when the source already scaled."""
    guards: GuardConfig = field(default_factory=GuardConfig)
    """Barrier mode's guards and the plant set they hold for (sherlearn.safety.guards)."""
    on_infeasible: str = "relax"
    """When no motion satisfies the guards and the joint limits: ``"relax"`` (default) takes
    the least-violating motion (Fault.GUARDS_RELAXED); ``"stop"`` stops the arm
    (Fault.INFEASIBLE). Measured on 6 randomised plants x 10^4 hostile ticks: stopping 203 mN
    and 958 ticks over 120 mN, relaxing 107 mN and none (the eye and the other arm push a
    stopped arm)."""
    max_command: tuple[float, float] = (1.0, 10.0)
    """|linear| [m/s] and |angular| [rad/s] components above these (80x and 19x the robots'
    speeds) are not a command but a fault (BAD_COMMAND)."""
    stale_after_s: float = 0.05
    """A force or joint reading older than this (10 FBG updates at 200 Hz) stops the arm."""
    twist_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 0.02, 0.02, 0.002)
    """W of the QP: linear [1], angular [m] (1 rad/s counts as 20 mm/s), roll about the shaft
    weighted low because SHER has no roll joint."""
    damping: float = 1e-8
    solver: str = "daqp"
    """qpsolvers backend; daqp was the fastest measured (benchmarks/safety_latency.py)."""

    def __post_init__(self) -> None:
        if len(self.scaling) != 6 or len(self.twist_weights) != 6:
            raise ConfigError("SafetyConfig.scaling and twist_weights need 6 values each")
        if self.on_infeasible not in ("relax", "stop"):
            raise ConfigError(f"SafetyConfig.on_infeasible must be 'relax' or 'stop', got "
                              f"{self.on_infeasible!r}")
        if not self.stale_after_s > 0:
            raise ConfigError("SafetyConfig.stale_after_s must be > 0")
        if not (len(self.max_command) == 2 and all(x > 0 for x in self.max_command)):
            raise ConfigError("SafetyConfig.max_command needs (linear m/s, angular rad/s) > 0")
