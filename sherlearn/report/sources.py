"""Report inputs: eval output folders (``metrics.json``) and LeRobot datasets (simulated,
recorded or imported from real SHER logs), read into one list of episodes.

    eval DIR/metrics.json (+ traces/*.npz)          \\
    dataset root/meta/info.json + data/*.parquet  --> [ReportEpisode(condition, metrics, trace)]
                   + conditions (sherlearn.record.read_conditions)

A dataset episode's metrics are computed here from its columns with
:func:`sherlearn.metrics.episode_metrics`, the function eval uses; features a dataset lacks
(an imported log has fewer) give NaN metrics, not an error. Only the sclera force is required.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.metrics import Limits, episode_metrics
from sherlearn.results import METRICS_FILE, load_trace, trace_path

Columns = dict[str, NDArray[np.float64]]

METRIC_COLUMNS = ("timestamp", "observation.sclera_force", "observation.sclera_force_norm",
                  "observation.tip_force", "observation.handle_wrench", "safety.afc_active",
                  "safety.desired_force", "safety.barrier_active", "safety.fault",
                  "safety.correction", "safety.guards")
OUTCOME_KEYS = frozenset({"seed", "success", "completion_time_s", "pins_touched",
                          "retina_contacts", "tracking_error_mean_um", "tracking_error_max_um"})
PRIMARY_KEYS = ("posture", "mode")
"""Shown as bare values, in this order: "sitting BMAT" as the paper writes it."""
GROUP_KEYS = ("posture", "mode", "policy", "safety", "operator", "condition", "dataset")
"""Condition keys that define a group by default. Others (day, trial, seed, outcomes, an
imported log's file name, rows and times) describe an episode, not its condition."""


@dataclass
class ReportEpisode:
    """One episode as the report sees it: its condition, metrics and (lazily) its trace."""

    source: str
    index: int
    condition: dict[str, Any]
    metrics: dict[str, Any]  # EpisodeMetrics.to_dict() layout
    load_trace: Callable[[], Mapping[str, NDArray[np.floating]] | None] = field(
        default=lambda: None, repr=False)

    def label(self, keys: Sequence[str] = GROUP_KEYS) -> str:
        return condition_label(self.condition, keys)


def condition_label(condition: Mapping[str, Any], keys: Sequence[str] = GROUP_KEYS) -> str:
    """The group of an episode: its ``label`` if it has one; else the values of ``keys``,
    posture and mode bare as in the paper ("sitting BMAT"), the others as ``key=value``."""
    if condition.get("label"):
        return str(condition["label"])
    parts = [str(condition[k]) for k in keys if k in PRIMARY_KEYS and condition.get(k) is not None]
    parts += [f"{k}={condition[k]}" for k in keys
              if k not in PRIMARY_KEYS and condition.get(k) is not None
              and not isinstance(condition[k], (dict, list))]
    return " ".join(parts) or "all"


def load_inputs(paths: list[Path], limits: Limits | None = None) -> list[ReportEpisode]:
    """Every episode of every input, in order. Raises DatasetError in one line.

    ``limits``: what a dataset's episodes are counted against (default :class:`Limits`); an
    eval output's were counted when it was written (its ``limits`` block)."""
    out: list[ReportEpisode] = []
    for p in paths:
        out.extend(load_input(p, limits))
    return out


def load_input(path: Path, limits: Limits | None = None) -> list[ReportEpisode]:
    if not path.exists():
        raise DatasetError(f"input {path} does not exist; pass eval output folders "
                           "(holding metrics.json) or dataset folders (holding meta/info.json)")
    if (path / METRICS_FILE).is_file():
        return load_eval_output(path)
    if (path / "meta" / "info.json").is_file():
        return load_dataset_episodes(path, limits)
    raise DatasetError(f"{path} is neither an eval output (no metrics.json) nor a LeRobot "
                       "dataset (no meta/info.json)")


# ---------------------------------------------------------------------------- eval outputs
def load_eval_output(path: Path) -> list[ReportEpisode]:
    try:
        doc = json.loads((path / METRICS_FILE).read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DatasetError(f"{path}/{METRICS_FILE} cannot be read ({err})") from None
    per = doc.get("per_episode")
    if not isinstance(per, list) or not per:
        raise DatasetError(f"{path}/metrics.json has no per_episode entries (an empty eval?)")
    cond = dict(doc.get("condition") or {})
    eps = []
    for k, row in enumerate(per):
        idx = int(row.get("index", k))
        c = {**cond, **(row.get("condition") or {}), "seed": row.get("seed")}
        if "limits" not in row and doc.get("limits"):
            row = {**row, "limits": doc["limits"]}
        eps.append(ReportEpisode(str(path), idx, c, row, _npz_loader(trace_path(path, idx))))
    return eps


def _npz_loader(p: Path) -> Callable[[], dict[str, NDArray[np.floating]] | None]:
    def load() -> dict[str, NDArray[np.floating]] | None:
        return load_trace(p) if p.is_file() else None

    return load


# ---------------------------------------------------------------------------- datasets
def read_info(root: Path) -> dict[str, Any]:
    try:
        info: dict[str, Any] = json.loads((root / "meta" / "info.json").read_text())
        return info
    except (OSError, json.JSONDecodeError) as err:
        raise DatasetError(f"{root}/meta/info.json cannot be read ({err})") from None


def read_dataset_columns(root: Path, keys: tuple[str, ...] = METRIC_COLUMNS
                         ) -> dict[int, Columns]:
    """Per-episode columns of a LeRobot v3 dataset, read from its parquet files.

    Returns ``{episode_index: {feature: (T, dim) float64}}``, each in frame order; features
    the dataset lacks are absent.
    """
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    info = read_info(root)
    feats = info.get("features", {})
    files = sorted((root / "data").glob("**/*.parquet"))
    if not files:
        raise DatasetError(f"dataset {root} has no episodes (no data/*.parquet files); "
                           "record or import some first")
    want = [k for k in keys if k in feats]
    if "observation.sclera_force" not in want and "observation.sclera_force_norm" not in want:
        raise DatasetError(f"dataset {root} has no observation.sclera_force feature; the report "
                           "needs the FBG sclera force (right Fx, Fy, left Fx, Fy) [N]")
    cols = ["episode_index", "frame_index", *want]
    tables = [pq.read_table(f, columns=[c for c in cols if c in pq.read_schema(f).names])
              for f in files]
    import pyarrow as pa

    table = pa.concat_tables(tables, promote_options="default")
    if table.num_rows == 0:
        raise DatasetError(f"dataset {root} has no frames; record or import some first")
    ep = table.column("episode_index").to_numpy()
    order = np.lexsort((table.column("frame_index").to_numpy(), ep))
    ep = ep[order]
    arrays: dict[str, NDArray[np.float64]] = {}
    for k in want:
        col = table.column(k).combine_chunks()
        if isinstance(col.type, (pa.ListType, pa.FixedSizeListType, pa.LargeListType)):
            flat = np.asarray(pc.list_flatten(col).to_numpy(zero_copy_only=False), dtype=float)
            arr: NDArray[np.float64] = flat.reshape(table.num_rows, -1)
        else:
            arr = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)
        arrays[k] = arr[order]
    out: dict[int, Columns] = {}
    bounds = np.flatnonzero(np.diff(ep)) + 1
    for idx in np.split(np.arange(len(ep)), bounds):
        out[int(ep[idx[0]])] = {k: v[idx] for k, v in arrays.items()}
    return out


CONDITION_COLUMN = "sherlearn.condition"
"""The per-frame string feature holding its episode's condition as JSON (written by
:class:`sherlearn.record.EpisodeWriter`): data columns are what lerobot's own edit tools
(``lerobot-edit-dataset`` delete, split, merge) carry over, with their episodes renumbered."""


def read_column_conditions(root: Path) -> dict[int, dict[str, Any]]:
    """Conditions per episode from the :data:`CONDITION_COLUMN` of the data files (the first
    non-empty value of each episode); empty for a dataset without that column."""
    import pyarrow.parquet as pq

    feats = read_info(root).get("features", {})
    if CONDITION_COLUMN not in feats:
        return {}
    out: dict[int, dict[str, Any]] = {}
    for f in sorted((root / "data").glob("**/*.parquet")):
        if CONDITION_COLUMN not in pq.read_schema(f).names:
            continue
        table = pq.read_table(f, columns=["episode_index", CONDITION_COLUMN])
        eps = table.column("episode_index").to_pylist()
        for ep, text in zip(eps, table.column(CONDITION_COLUMN).to_pylist(), strict=True):
            if int(ep) in out or not text:
                continue
            try:
                cond = json.loads(text)
            except ValueError:
                raise DatasetError(f"{f}: the {CONDITION_COLUMN} of episode {ep} is not JSON"
                                   ) from None
            if isinstance(cond, dict):
                out[int(ep)] = cond
    return out


def read_episode_conditions(root: Path) -> dict[int, dict[str, Any]]:
    """Conditions per episode: from the data's :data:`CONDITION_COLUMN` (it survives
    lerobot's edit tools), else from ``meta/sherlearn.json`` (datasets recorded before it, via
    sherlearn.record.read_conditions); an episode known to neither has none (the report then
    groups it by its dataset)."""
    conds = read_column_conditions(root)
    try:
        from sherlearn.record import read_conditions
    except ImportError:
        return conds
    try:
        side = read_conditions(root) or {}
    except (FileNotFoundError, KeyError, ValueError, DatasetError):
        side = {}
    return {**{int(k): dict(v or {}) for k, v in side.items()}, **conds}


def load_dataset_episodes(root: Path, limits: Limits | None = None) -> list[ReportEpisode]:
    info = read_info(root)
    if int(info.get("total_episodes", 1) or 0) == 0:
        raise DatasetError(f"dataset {root} has no episodes; record or import some first")
    fps = float(info.get("fps") or 0) or None
    columns = read_dataset_columns(root)
    conds = read_episode_conditions(root)
    eps = []
    for idx, cols in columns.items():
        cond = dict(conds.get(idx, {}))
        if not any(cond.get(k) is not None for k in ("label", *GROUP_KEYS)):
            cond["dataset"] = root.name  # no condition recorded: the dataset is the group
        outcome = {k: cond[k] for k in OUTCOME_KEYS if cond.get(k) is not None}
        m = episode_metrics(cols, outcome, dt_s=1.0 / fps if fps else None,
                            limits=limits).to_dict()
        if m.get("seed") is None:
            m["seed"] = None

        def load(c: Columns = cols) -> Columns:
            return c

        eps.append(ReportEpisode(str(root), idx, cond, m, load))
    return eps
