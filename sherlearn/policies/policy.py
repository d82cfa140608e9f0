"""A loaded policy (:class:`Policy`: observation dict in, nominal twist out) and the check
of a checkpoint's features against the environment's (:func:`check_features`).

The feature check: the checkpoint names the input features it was trained on (keys, shapes,
element names). They must match the environment's (by default sherlearn's data contract,
:mod:`sherlearn.features`); a mismatch is refused with a :class:`CheckpointError` naming it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import CheckpointError
from sherlearn.features import LEGACY_STATE_DIM, STATE_NAMES
from sherlearn.policies.specs import ACTION_KEY, FeatureSpec

ExpectFeatures = Mapping[str, Any]  # key -> shape tuple, FeatureSpec, or gym Box; or a gym Dict


class Policy:
    """A loaded policy: ``policy(observation) -> (12,) float32`` nominal twist; ``reset()``.

    Attributes:
        kind: ``"bc"``, ``"act"``, ``"diffusion"``, ``"sac"``, ``"ppo"``, or
            ``"lerobot:<type>"`` for a folder lerobot's trainer wrote.
        inputs: the observation features it reads (key -> :class:`FeatureSpec`).
        config: the checkpoint's ``config.json``.
        path: the checkpoint folder.
        compose: the input selection's composer (:class:`sherlearn.policies.inputs.Composer`):
            the observation's features -> the model's vector; None: the features as they are.
    """

    def __init__(self, kind: str, actor: Any, inputs: dict[str, FeatureSpec],
                 action: FeatureSpec, config: dict[str, Any], path: Path,
                 compose: Any = None) -> None:
        self.kind = kind
        self._actor = actor
        self.inputs = inputs
        self.action = action
        self.config = config
        self.path = path
        self.compose = compose

    @property
    def privileged(self) -> bool:
        """It reads the simulator's waypoint (``--privileged``, or a checkpoint from before
        input selections): not deployable on the real pair."""
        from sherlearn.policies.inputs import needs_privileged

        return needs_privileged(self.config, self.inputs)

    def reset(self) -> None:
        """Call at the start of every episode (clears action queues and histories)."""
        self._actor.reset()

    def __call__(self, observation: Mapping[str, NDArray[np.floating]]) -> NDArray[np.float32]:
        obs = {}
        for key, spec in self.inputs.items():
            if key not in observation:
                raise CheckpointError(f"policy {self.path} needs observation key {key!r}; the "
                                      f"observation has {sorted(observation)}")
            val = np.asarray(observation[key], dtype=np.float32)
            if _legacy_state(key, spec.shape, val.shape):
                val = val[: spec.shape[0]]
            if val.shape != spec.shape:
                raise CheckpointError(f"policy {self.path}: observation {key!r} has shape "
                                      f"{val.shape}, the checkpoint expects {spec.shape}")
            obs[key] = val
        if self.compose is not None:
            obs = self.compose(obs)
        out = np.asarray(self._actor(obs), dtype=np.float32).reshape(-1)
        if out.shape != self.action.shape:
            raise CheckpointError(f"policy {self.path} produced shape {out.shape}, expected "
                                  f"{self.action.shape}")
        return out

    @property
    def fps(self) -> int | None:
        """The rate the policy was trained at (its dataset's fps after ``--fps``); None when
        the checkpoint does not say (lerobot's own folders, RL policies)."""
        fps = (self.config.get("dataset") or {}).get("fps")
        return int(fps) if fps else None

    def __repr__(self) -> str:
        return f"Policy(kind={self.kind!r}, path={str(self.path)!r}, inputs={list(self.inputs)})"


class AtRate:
    """A policy acting at its own rate inside a faster control loop: asked every ``every``-th
    tick, its action held in between (a zero-order hold, as a robot's command interface holds
    its last command). A chunk trained at 25 fps then plays back at 25 fps on a 100 Hz loop,
    not four times too fast.

    Every action still goes through the safety layer, each tick."""

    def __init__(self, policy: Any, every: int) -> None:
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        self.policy = policy
        self.every = every
        self._tick = 0
        self._last: NDArray[np.float32] | None = None

    def reset(self) -> None:
        self._tick, self._last = 0, None
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset()

    def __call__(self, observation: Mapping[str, NDArray[np.floating]]) -> NDArray[np.float32]:
        if self._last is None or self._tick % self.every == 0:
            self._last = np.asarray(self.policy(observation), dtype=np.float32)
        self._tick += 1
        return self._last.copy()

    def __getattr__(self, name: str) -> Any:  # kind, inputs, config, path, fps
        return getattr(self.policy, name)


def at_control_rate(policy: Any, control_rate_hz: int) -> Any:
    """``policy`` acting at the rate it was trained at (:class:`AtRate`), on a loop at
    ``control_rate_hz``; unchanged when it was trained at that rate or does not say.

    Raises:
        CheckpointError: its rate does not divide the loop's."""
    fps = getattr(policy, "fps", None)
    if not fps or fps == control_rate_hz:
        return policy
    if fps > control_rate_hz or control_rate_hz % fps:
        raise CheckpointError(f"policy {getattr(policy, 'path', '')} was trained at {fps} fps, "
                              f"which does not divide the {control_rate_hz} Hz control loop; "
                              "retrain with a --fps that divides it")
    return AtRate(policy, control_rate_hz // fps)


def contract_features() -> dict[str, FeatureSpec]:
    """sherlearn's data contract (the environment's observation and the action) as specs."""
    from sherlearn.features import FEATURES, VISION_FEATURE

    return {f.key: FeatureSpec(f.key, (f.dim,), f.names) for f in (*FEATURES, VISION_FEATURE)}


def _as_spec(key: str, val: Any) -> FeatureSpec:
    if isinstance(val, FeatureSpec):
        return val
    shape = getattr(val, "shape", val)  # a gym Box, or a shape tuple
    if isinstance(val, Mapping):  # {"shape": ..., "names": ...}
        return FeatureSpec.from_json(key, {"names": None, **val})
    return FeatureSpec(key, tuple(int(s) for s in shape))


def _expected(expect: ExpectFeatures | Any | None) -> dict[str, FeatureSpec]:
    if expect is None:
        return contract_features()
    spaces = getattr(expect, "spaces", None)  # gym.spaces.Dict
    items = spaces.items() if spaces is not None else expect.items()
    return {k: _as_spec(k, v) for k, v in items}


def _legacy_state(key: str, have: tuple[int, ...], given: tuple[int, ...]) -> bool:
    """A checkpoint trained on ``observation.state`` from before the sclera force was appended
    to it (:data:`sherlearn.features.LEGACY_STATE_DIM` elements, a prefix of today's): it reads
    the first elements of today's state, which are the same (called per tick: no import)."""
    return (key == "observation.state" and have == (LEGACY_STATE_DIM,)
            and given == (len(STATE_NAMES),))


def check_features(path: Path, inputs: Mapping[str, FeatureSpec], action: FeatureSpec,
                   expect: ExpectFeatures | Any | None = None) -> None:
    """Refuse a checkpoint whose features do not match; the message names each mismatch."""
    want = _expected(expect)
    problems = []
    for key, spec in {**inputs, ACTION_KEY: action}.items():
        if key == ACTION_KEY and key not in want:
            want_spec: FeatureSpec | None = contract_features()[ACTION_KEY]
        else:
            want_spec = want.get(key)
        if want_spec is None and key.startswith("observation.images."):
            continue  # a camera: rendered at the checkpoint's size (policies.camera)
        if want_spec is None:
            problems.append(f"{key!r} is not in the environment's features "
                            f"({sorted(want)})")
            continue
        if _legacy_state(key, spec.shape, want_spec.shape) and (
                spec.names is None or want_spec.names is None
                or tuple(spec.names) == tuple(want_spec.names)[: spec.shape[0]]):
            continue
        if spec.shape != want_spec.shape:
            problems.append(f"{key!r} has shape {spec.shape} in the checkpoint but "
                            f"{want_spec.shape} in the environment")
        elif spec.names is not None and want_spec.names is not None and \
                tuple(spec.names) != tuple(want_spec.names):
            diff = [f"{a}!={b}" for a, b in zip(spec.names, want_spec.names, strict=True)
                    if a != b]
            problems.append(f"{key!r} element names differ: checkpoint vs environment "
                            f"{', '.join(diff[:4])}")
    if problems:
        raise CheckpointError(f"checkpoint {path} does not match the environment's features: "
                              + "; ".join(problems) + " (retrain on data recorded with this "
                              "sherlearn, or evaluate in the environment it was trained for)")
