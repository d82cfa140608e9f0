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


STATE_KEY = "observation.state"
VISION_KEY = "observation.vision"
SELECTION_KEY = "selection"  # the checkpoint config's entry (sherlearn.json / config.json)


@dataclass(frozen=True)
class InputSelection:
    """Which elements of which observation features a policy reads, by element name.

    ``parts`` are ``(source key, element names)`` in order; the model reads their
    concatenation under ``target`` (``observation.state``: lerobot's OBS_STATE), every other
    input key (the sclera force, images) as it is. ``privileged``: the parts hold the
    simulator's waypoint (:data:`sherlearn.features.PRIVILEGED_STATE_NAMES`; ``--privileged``).
    """

    parts: tuple[tuple[str, tuple[str, ...]], ...]
    privileged: bool = False
    target: str = STATE_KEY

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for _, names in self.parts for n in names)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.parts)

    def indices(self, specs: dict[str, FeatureSpec]) -> list[tuple[str, list[int]]]:
        """Each part's element positions in its source feature (``specs``: the sources')."""
        from sherlearn.errors import ConfigError

        out = []
        for key, names in self.parts:
            have = specs[key].names
            missing = [n for n in names if have is None or n not in have]
            if missing:
                raise ConfigError(f"input {key!r} lacks element(s) {missing[:4]}; it has "
                                  f"{list(have or ())[:8]}...")
            assert have is not None
            out.append((key, [have.index(n) for n in names]))
        return out

    def to_json(self) -> dict[str, Any]:
        return {"target": self.target, "privileged": self.privileged,
                "parts": [[k, list(names)] for k, names in self.parts]}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> InputSelection:
        return cls(tuple((str(k), tuple(names)) for k, names in d["parts"]),
                   bool(d.get("privileged", False)), str(d.get("target", STATE_KEY)))
