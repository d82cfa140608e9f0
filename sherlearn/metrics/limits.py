"""The force levels an episode is counted against, and the names they give the metrics."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.params import AFC_THRESHOLD_N, SCLERA_LIMIT_N


def _mn_label(value_mn: float) -> str:
    """120.0 -> "120", 112.5 -> "112.5": the level as it appears in a metric's name."""
    return f"{value_mn:.3f}".rstrip("0").rstrip(".")


@dataclass(frozen=True)
class Limits:
    """The force levels an episode is counted against [N]."""

    sclera_limit_n: float = SCLERA_LIMIT_N
    """The safe sclera force (sherlearn.params.SCLERA_LIMIT_N, 120 mN)."""
    afc_threshold_n: float = AFC_THRESHOLD_N
    """The AFC's activation threshold T_s (sherlearn.params.AFC_THRESHOLD_N, 100 mN)."""

    def __post_init__(self) -> None:
        for name in ("sclera_limit_n", "afc_threshold_n"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"Limits.{name} must be a finite force > 0 [N], got {v!r}")

    @property
    def sclera_limit_mN(self) -> float:
        return self.sclera_limit_n * 1e3

    @property
    def afc_threshold_mN(self) -> float:
        return self.afc_threshold_n * 1e3

    @property
    def over_limit_key(self) -> str:
        """``pct_time_sclera_over_120mN`` at the default limit."""
        return f"pct_time_sclera_over_{_mn_label(self.sclera_limit_mN)}mN"

    @property
    def over_threshold_key(self) -> str:
        """``pct_time_sclera_over_100mN`` at the default threshold."""
        return f"pct_time_sclera_over_{_mn_label(self.afc_threshold_mN)}mN"

    def key(self) -> tuple[float, float]:
        """(limit, threshold) [mN], rounded to 1 nN: equal for limits that print the same
        (a block read back from JSON may differ from the original in the last bit)."""
        return round(self.sclera_limit_mN, 6), round(self.afc_threshold_mN, 6)

    def to_dict(self) -> dict[str, float]:
        """The ``limits`` block of the JSON layout, in mN."""
        return {"sclera_limit_mN": self.sclera_limit_mN,
                "afc_threshold_mN": self.afc_threshold_mN}

    @classmethod
    def from_dict(cls, block: Mapping[str, Any] | None) -> Limits:
        """The inverse of :meth:`to_dict`; no block (an output written before the block
        existed) means the default limits."""
        if not block:
            return cls()
        try:
            return cls(float(block["sclera_limit_mN"]) / 1e3,
                       float(block["afc_threshold_mN"]) / 1e3)
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"a limits block needs sclera_limit_mN and afc_threshold_mN, "
                              f"got {dict(block)!r}") from None


def common_limits(rows: Sequence[Mapping[str, Any]], limits: Limits | None = None) -> Limits:
    """The one set of limits that episodes (``to_dict`` rows) were counted against: their
    ``limits`` blocks (a row without one counts as the default) and ``limits`` if given.

    Raises:
        ConfigError: they disagree (figures over different limits do not aggregate).
    """
    found = [Limits.from_dict(r.get("limits")) for r in rows]
    if limits is not None:
        found.insert(0, limits)
    seen = {lim.key(): lim for lim in reversed(found)}  # the first of each, by its mN values
    if len(seen) > 1:
        levels = ", ".join(sorted(f"{a:g}/{b:g} mN" for a, b in seen))
        raise ConfigError(f"episodes counted against different limits (sclera limit / AFC "
                          f"threshold: {levels}); aggregate them separately")
    return next(iter(seen.values())) if seen else Limits()
