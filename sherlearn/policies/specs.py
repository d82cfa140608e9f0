"""What a checkpoint says about its features: names, shapes and element names.

The training data's in-memory form (columns, windows) is the trainer's
(:mod:`sherlearn.train.data`); acting needs only these specs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

DEFAULT_INPUTS: tuple[str, ...] = ("observation.state", "observation.sclera_force")
ACTION_KEY = "action"


@dataclass(frozen=True)
class FeatureSpec:
    """Name, shape and element names of one vector feature (what a checkpoint carries)."""

    key: str
    shape: tuple[int, ...]
    names: tuple[str, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        return {"shape": list(self.shape), "names": None if self.names is None else list(self.names)}

    @classmethod
    def from_json(cls, key: str, d: dict[str, Any]) -> FeatureSpec:
        names = d.get("names")
        return cls(key, tuple(int(s) for s in d["shape"]), None if names is None else tuple(names))
