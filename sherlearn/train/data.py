"""Demonstrations in memory for training: a sherlearn LeRobot dataset as column arrays.

    LeRobotDataset(root) -> Columns (numpy, one row per frame, episode bounds) -> Windows
    (index sampling with action chunks / observation history, padded inside each episode)

Reading every column once through arrow and sampling windows by fancy indexing is ~100x faster
than a per-item ``DataLoader`` over ``LeRobotDataset.__getitem__`` with ``delta_timestamps``
(DESIGN.md section 7 measures ~8k frames/s for the latter); the windows are the same ones
lerobot builds (``action_is_pad`` past an episode's end, the first frame repeated before it).
The normalisation statistics are lerobot's own (``meta.stats``), never recomputed here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError, DatasetError
from sherlearn.policies.specs import ACTION_KEY, DEFAULT_INPUTS, FeatureSpec, InputSelection


@dataclass
class Columns:
    """Whole columns of a dataset, float32, plus episode bounds and lerobot's statistics."""

    arrays: dict[str, NDArray[np.float32]]  # key -> (N, dim)
    episode_index: NDArray[np.int64]  # (N,)
    ep_start: NDArray[np.int64]  # (N,) first row of each row's episode
    ep_end: NDArray[np.int64]  # (N,) one past the last row of each row's episode
    stats: dict[str, dict[str, NDArray[np.float32]]]  # key -> {"mean", "std", "min", "max"}
    specs: dict[str, FeatureSpec]
    fps: int
    root: str
    image_keys: tuple[str, ...] = ()
    selection: InputSelection | None = None  # composed into arrays[selection.target]
    sources: dict[str, FeatureSpec] = field(default_factory=dict)  # the selection's sources
    train_rows: NDArray[np.int64] | None = None  # rows trained on (None: all; see hold_out)

    @property
    def num_frames(self) -> int:
        return int(self.episode_index.shape[0])

    @property
    def num_episodes(self) -> int:
        return int(np.unique(self.episode_index).size)

    def subsample(self, stride: int) -> Columns:
        """Every ``stride``-th frame of each episode (an ``--fps`` lower than the recording)."""
        if stride <= 1:
            return self
        frame_in_ep = np.arange(self.num_frames) - self.ep_start
        keep = np.flatnonzero(frame_in_ep % stride == 0)
        if self.train_rows is not None:
            raise ConfigError("subsample the columns before holding episodes out")
        arrays = {k: v[keep] for k, v in self.arrays.items()}
        ep = self.episode_index[keep]
        start, end = _bounds(ep)
        return replace(self, arrays=arrays, episode_index=ep, ep_start=start, ep_end=end,
                       fps=self.fps // stride)

    def draw(self, rng: np.random.Generator, size: int) -> NDArray[np.int64]:
        """``size`` rows to train on, uniformly (held-out episodes never)."""
        if self.train_rows is None:
            return rng.integers(0, self.num_frames, size=size)
        return self.train_rows[rng.integers(0, self.train_rows.size, size=size)]

    def episodes(self) -> list[int]:
        return [int(e) for e in np.unique(self.episode_index)]

    def hold_out(self, n: int) -> tuple[Columns, list[int], NDArray[np.int64]]:
        """The last ``n`` episodes held out: (columns that train on the rest, the held-out
        episode indices, their rows). ``n`` 0: nothing held out."""
        eps = self.episodes()
        if n == 0:
            return self, [], np.zeros(0, dtype=np.int64)
        if n >= len(eps):
            raise ConfigError(f"--val-episodes {n} leaves nothing to train on: the dataset "
                              f"{self.root} has {len(eps)} episodes; pass fewer (0: none)")
        val = eps[-n:]
        held = np.isin(self.episode_index, val)
        return (replace(self, train_rows=np.flatnonzero(~held)), val, np.flatnonzero(held))

    def input_features(self, keys: Sequence[str]) -> dict[str, Any]:
        """The checkpoint's ``features.inputs`` for model inputs ``keys``: the observation's
        own features (a composed key: its sources, which the policy reads at run time)."""
        out: dict[str, Any] = {}
        for k in keys:
            if self.selection is not None and k == self.selection.target:
                out.update({s: self.sources[s].to_json() for s in self.selection.keys})
            else:
                out[k] = self.specs[k].to_json()
        return out

    def selection_config(self) -> dict[str, Any]:
        """``{"selection": ...}`` for the checkpoint config (empty without a selection)."""
        from sherlearn.policies.specs import SELECTION_KEY

        return {} if self.selection is None else {SELECTION_KEY: self.selection.to_json()}


def compose_columns(cols: Columns, selection: InputSelection) -> Columns:
    """``cols`` with ``selection``'s parts as one column under its target; its statistics the
    sources' (lerobot's meta/stats.json) sliced element-wise, never recomputed."""
    from sherlearn.policies.inputs import Composer

    composer = Composer(selection, cols.specs)
    arrays = composer(cols.arrays)
    bad = np.flatnonzero(~np.isfinite(arrays[selection.target]).all(axis=0))
    if bad.size:
        names = [selection.names[i] for i in bad[:4]]
        raise DatasetError(f"dataset {cols.root}: input element(s) {names} hold NaN/inf; "
                           "re-record them, or leave them out")
    stats = {k: v for k, v in cols.stats.items() if k not in selection.keys}
    stats[selection.target] = composer.stats(cols.stats)
    specs = {k: v for k, v in cols.specs.items() if k not in selection.keys}
    specs[selection.target] = composer.spec()
    return replace(cols, arrays=arrays, stats=stats, specs=specs, selection=selection,
                   sources={k: cols.specs[k] for k in selection.keys})


def _bounds(ep: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    change = np.flatnonzero(np.diff(ep)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [ep.size]])
    lengths = ends - starts
    return np.repeat(starts, lengths), np.repeat(ends, lengths)


def open_dataset(root: str | Path, repo_id: str | None = None) -> Any:
    """``LeRobotDataset`` at ``root`` (offline), with a one-line error when it is not one."""
    root = Path(root)
    info = root / "meta" / "info.json"
    if not info.is_file():
        raise DatasetError(f"{root} is not a LeRobot dataset (no meta/info.json); record one with "
                           f"`sherlearn record --episodes N --root {root}`")
    from sherlearn.record import load_dataset  # it checks the dataset's integrity first

    return load_dataset(root, repo_id)


def load_columns(root: str | Path, keys: Sequence[str] = (*DEFAULT_INPUTS, ACTION_KEY),
                 optional: Sequence[str] = ()) -> Columns:
    """Read ``keys`` (and those of ``optional`` the dataset has) of the dataset at ``root``
    into memory (float32 columns)."""
    ds = open_dataset(root)
    feats = ds.meta.features
    keys = [*keys, *(k for k in optional if k in feats and k not in keys)]
    missing = [k for k in keys if k not in feats]
    if missing:
        have = sorted(k for k in feats if not k.endswith("index") and k != "timestamp")
        raise DatasetError(f"dataset {root} lacks feature(s) {missing}; it has {have}")
    table = ds.hf_dataset.with_format(None).data
    arrays: dict[str, NDArray[np.float32]] = {}
    specs: dict[str, FeatureSpec] = {}
    for k in keys:
        shape = tuple(int(s) for s in feats[k]["shape"])
        col = table.column(k).combine_chunks()
        flat = np.asarray(col.flatten() if hasattr(col, "flatten") else col, dtype=np.float32)
        arrays[k] = flat.reshape(len(table), *shape)
        names = feats[k].get("names")
        specs[k] = FeatureSpec(k, shape, tuple(names) if isinstance(names, list) else None)
    ep = np.asarray(table.column("episode_index").to_numpy(), dtype=np.int64)
    order = np.argsort(np.asarray(table.column("index").to_numpy()), kind="stable")
    arrays = {k: v[order] for k, v in arrays.items()}
    ep = ep[order]
    start, end = _bounds(ep)
    stats: dict[str, dict[str, NDArray[np.float32]]] = {}
    for k in keys:
        st = ds.meta.stats.get(k) if ds.meta.stats else None
        if st is None:
            raise DatasetError(f"dataset {root} has no statistics for {k} (meta/stats.json)")
        stats[k] = {s: np.asarray(st[s], dtype=np.float32).reshape(-1)
                    for s in ("mean", "std", "min", "max", "q01", "q99")
                    if s in st or s in ("mean", "std", "min", "max")}
    image_keys = tuple(k for k, f in feats.items() if f.get("dtype") in ("image", "video"))
    return Columns(arrays, ep, start, end, stats, specs, int(ds.fps), str(root), image_keys)


def window(arr: NDArray[np.float32], idx: NDArray[np.int64], offsets: NDArray[np.int64],
           ep_start: NDArray[np.int64], ep_end: NDArray[np.int64]
           ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Rows ``idx + offsets`` of ``arr`` clamped inside each row's episode, and the pad mask.

    Returns:
        (B, len(offsets), dim) values and (B, len(offsets)) ``is_pad`` (True where clamped).
    """
    raw = idx[:, None] + offsets[None, :]
    lo, hi = ep_start[idx][:, None], ep_end[idx][:, None] - 1
    clamped = np.clip(raw, lo, hi)
    return arr[clamped], raw != clamped
