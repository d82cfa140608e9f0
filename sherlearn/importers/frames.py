"""Imported episodes as column arrays of sherlearn's dataset features.

Every feature of :data:`sherlearn.features.FEATURES` is present in every imported frame, so an
imported dataset has exactly the features of a recorded one. What a source does not hold is NaN
(not zero: a zero would read as a measured zero force); the episode's condition lists the arms
the source had (``arms``) and where it came from.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError
from sherlearn.features import FEATURE_BY_KEY, FEATURES, fill_copies

F32 = np.float32


@dataclass
class Episode:
    """One imported episode: per feature a (T, dim) float32 array, plus its provenance."""

    frames: dict[str, NDArray[np.float32]]
    task: str
    condition: dict[str, Any] = field(default_factory=dict)
    rate_hz: float | None = None
    """The source's own sample rate, where rows are taken one per frame (CSV)."""

    @property
    def length(self) -> int:
        return int(next(iter(self.frames.values())).shape[0])

    def frame(self, i: int) -> dict[str, NDArray[np.float32]]:
        return fill_copies({k: v[i] for k, v in self.frames.items()})


def blank(n: int) -> dict[str, NDArray[np.float32]]:
    """All features, ``n`` frames, NaN everywhere."""
    return {f.key: np.full((n, f.dim), np.nan, dtype=F32) for f in FEATURES}


def element_index(key: str, name: str) -> int:
    """Index of element ``name`` in feature ``key``; ConfigError listing the valid ones."""
    feat = FEATURE_BY_KEY.get(key)
    if feat is None:
        raise ConfigError(f"unknown feature {key!r}; features are: "
                          f"{', '.join(f.key for f in FEATURES)}")
    try:
        return feat.names.index(name)
    except ValueError:
        raise ConfigError(f"feature {key} has no element {name!r}; its elements are: "
                          f"{', '.join(feat.names)}") from None


def put(frames: dict[str, NDArray[np.float32]], key: str, names: list[str] | tuple[str, ...],
        values: NDArray[np.floating]) -> None:
    """Write (T, len(names)) ``values`` into the named elements of feature ``key``."""
    idx = [element_index(key, n) for n in names]
    frames[key][:, idx] = np.asarray(values, dtype=F32).reshape(len(frames[key]), len(idx))
