"""``sherlearn repair``: a damaged dataset back to its last good state, everything removed kept.

    inspect (sherlearn.record.integrity) -> no damage: complete an interrupted save, done
    plan (sherlearn.record.repair_plan):
    intact files: present, the size the sidecar recorded, a readable parquet footer
    keep episodes 0..m-1: the longest run whose metadata row and data (and video) files are
        intact and contiguous (dataset_from_index of each = dataset_to_index of the one before)
    move everything else (later episodes' files, damaged files, staged files) to
        <root>.repair-<UTC time>/ (same relative paths), with the old info/stats/tasks/sidecar
    info.json, stats.json, tasks.parquet for m episodes: the sidecar's last commit, byte for
        byte, where it is the state kept; else info.json with m episodes and stats aggregated
        from the kept episodes' own stats (lerobot's aggregate_stats); the sidecar recommitted

Nothing is deleted: the backup folder holds every file moved or replaced.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sherlearn.errors import DatasetError
from sherlearn.record.files import (
    INFO,
    SNAPSHOT_FILES,
    STAGE,
    TRACKED_DIRS,
    atomic_write_bytes,
    disk_commit,
)
from sherlearn.record.integrity import DatasetState, inspect, settle
from sherlearn.record.repair_plan import Plan, plan_repair
from sherlearn.record.spec import SIDECAR


@dataclass(frozen=True)
class RepairResult:
    """What :func:`repair` did (or, with ``dry_run``, would do).

    Attributes:
        episodes, frames: what the dataset holds afterwards.
        dropped: episode indices dropped (their files are in the backup).
        lines: what was done, one line each.
        backup: the folder holding every file moved or replaced (None: nothing was).
    """

    episodes: int
    frames: int
    dropped: tuple[int, ...]
    lines: tuple[str, ...]
    backup: Path | None


def repair(root: str | Path, dry_run: bool = False) -> RepairResult:
    """Restore the last good state of the dataset at ``root`` (see the module docstring).

    Args:
        dry_run: say what would be done; change nothing.

    Raises:
        DatasetError: ``root`` is not a dataset (no info.json, no commit holding one).
    """
    root = Path(root)
    if not (root / "meta").is_dir():
        raise DatasetError(f"no dataset at {root} (no meta/ folder)")
    side, side_problem = _sidecar(root)
    state = inspect(root, side)
    if not state.damage and not side_problem:
        return _undamaged(root, side, state, dry_run)
    plan = plan_repair(root, side, side_problem, state)
    if dry_run:
        return RepairResult(plan.m, plan.frames, plan.dropped, tuple(plan.lines), None)
    backup = _backup_folder(root)
    _apply(root, plan, backup, side_problem is not None)
    if side is not None:
        side["conditions"] = {k: v for k, v in side.get("conditions", {}).items()
                              if int(k) < plan.m}
        side.pop("previous", None)
        side["commit"] = disk_commit(root, plan.m, plan.frames)
        atomic_write_bytes(root / SIDECAR, json.dumps(side, indent=1).encode())
    after = inspect(root, side)
    if after.damage:
        raise DatasetError(f"{root}: still damaged after repair ({after.damage[0]}); the "
                           f"files moved are in {backup}")
    plan.lines.append(f"backup of every file moved or replaced: {backup}")
    return RepairResult(plan.m, plan.frames, plan.dropped, tuple(plan.lines), backup)


def _undamaged(root: Path, side: dict[str, Any] | None, state: DatasetState,
               dry_run: bool) -> RepairResult:
    """Nothing is damaged: complete an interrupted save (unless ``dry_run``)."""
    lines = [] if dry_run else settle(root, side, state)
    if dry_run and (state.interrupted or (root / STAGE).exists()):
        lines = ["would complete an interrupted save"]
    n = int((side or {}).get("commit", {}).get("total_episodes", state.episodes)) \
        if state.interrupted else state.episodes
    return RepairResult(n, state.frames, (), ("nothing is damaged", *lines), None)


def _sidecar(root: Path) -> tuple[dict[str, Any] | None, str | None]:
    path = root / SIDECAR
    if not path.exists():
        return None, None
    try:
        side = json.loads(path.read_text())
        if not isinstance(side, dict):
            raise ValueError("not an object")
    except ValueError as err:
        return None, f"{SIDECAR} is corrupt ({err}): episode conditions are only in the backup"
    return side, None


def _backup_folder(root: Path) -> Path:
    """A new ``<root>.repair-<UTC time>`` folder beside ``root``."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    backup = root.parent / f"{root.name}.repair-{stamp}"
    for i in range(1, 100):  # two repairs within a second: a folder each
        try:
            backup.mkdir()
            break
        except FileExistsError:
            backup = root.parent / f"{root.name}.repair-{stamp}-{i}"
    return backup


def _apply(root: Path, plan: Plan, backup: Path, sidecar_unreadable: bool) -> None:
    """Back up, move, rewrite and write as planned (info.json last)."""
    if sidecar_unreadable:  # unreadable: it goes, whole, to the backup
        (backup / SIDECAR).parent.mkdir(parents=True, exist_ok=True)
        os.replace(root / SIDECAR, backup / SIDECAR)
    for rel in (*SNAPSHOT_FILES, SIDECAR, *plan.rewrite):
        if (root / rel).exists():
            (backup / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(root / rel, backup / rel)
    if (root / STAGE).exists():
        os.replace(root / STAGE, backup / STAGE)
    for rel in plan.move:
        (backup / rel).parent.mkdir(parents=True, exist_ok=True)
        os.replace(root / rel, backup / rel)
    for rel in plan.rewrite:
        if rel.startswith("meta/episodes/"):
            _filter_parquet(root / rel, "episode_index", plan.m)
        else:
            _filter_parquet(root / rel, "index", plan.frames)
    for rel in ("meta/tasks.parquet", "meta/stats.json", INFO):  # info.json last
        if rel in plan.new_small:
            atomic_write_bytes(root / rel, plan.new_small[rel])
    for d in TRACKED_DIRS:  # folders the moves left empty
        if (root / d).is_dir():
            for sub in sorted((root / d).rglob("*"), reverse=True):
                if sub.is_dir() and not any(sub.iterdir()):
                    sub.rmdir()


def _filter_parquet(path: Path, column: str, limit: int) -> int:
    """Rewrite ``path`` (temporary file + ``os.replace``) with only the rows where
    ``column < limit``; returns the rows kept."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    kept = table.filter(pc.less(table.column(column), limit))
    tmp = path.with_name(f".{path.name}.repair")
    pq.write_table(kept, tmp, compression="snappy")
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return int(kept.num_rows)
