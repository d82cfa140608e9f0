"""What ``sherlearn repair`` will do to a damaged dataset (:mod:`sherlearn.record.repair` does it).

    intact files: present, the size the sidecar recorded, a readable parquet footer
    keep episodes 0..m-1: the longest run whose metadata row and data (and video) files are
        intact and contiguous (dataset_from_index of each = dataset_to_index of the one before)
    move everything else (later episodes' files, damaged files) to the backup; rewrite files
        that hold kept and dropped rows
    info.json, stats.json, tasks.parquet for m episodes: the sidecar's last commit, byte for
        byte, where it is the state kept; else info.json with m episodes and stats aggregated
        from the kept episodes' own stats (lerobot's aggregate_stats)
"""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sherlearn.errors import DatasetError
from sherlearn.record.files import INFO, commit_files, file_sizes, parquet_rows
from sherlearn.record.integrity import DatasetState


@dataclass
class Plan:
    """What a repair does: keep episodes 0..m-1 (``frames`` frames), move ``move`` to the
    backup, rewrite ``rewrite`` without the dropped rows, write ``new_small``."""

    m: int
    frames: int
    dropped: tuple[int, ...]
    lines: list[str]
    move: list[str] = field(default_factory=list)
    rewrite: list[str] = field(default_factory=list)
    new_small: dict[str, bytes] = field(default_factory=dict)


def plan_repair(root: Path, side: dict[str, Any] | None, side_problem: str | None,
                state: DatasetState) -> Plan:
    """Which episodes stay, which files move, are rewritten or written anew."""
    info = _plan_info(root, side)
    sizes = _recorded_sizes(side)
    on_disk = file_sizes(root)
    intact = {rel for rel in on_disk if _intact(root, rel, sizes)}
    rows, holds = _episode_rows(root, intact)
    m, frames, why = _kept_run(root, info, rows, intact)
    before = max([int(info.get("total_episodes", 0)), *[e + 1 for e in rows]], default=0)
    plan = Plan(m, frames, tuple(range(m, before)),
                list(state.damage) if not side_problem else [side_problem, *state.damage])
    plan.lines.append(f"keeping episodes 0..{m - 1} ({frames} frames)" if m else
                      "keeping no episode")
    if plan.dropped:
        plan.lines.append(f"dropping episode(s) {plan.dropped[0]}..{plan.dropped[-1]}: "
                          f"episode {m}: {why}")
    kept_rows = [rows[e] for e in range(m)]
    _plan_files(root, info, kept_rows, holds, on_disk, plan)
    _plan_small_files(root, side, info, intact, kept_rows, plan)
    return plan


def _plan_info(root: Path, side: dict[str, Any] | None) -> dict[str, Any]:
    """The info.json to start from: the current one if it reads, else the last commit's."""
    try:
        info = json.loads((root / INFO).read_text())
        if isinstance(info, dict) and "features" in info and "data_path" in info:
            return info
    except (OSError, ValueError):
        pass
    for key in ("commit", "previous"):
        snap = ((side or {}).get(key) or {}).get("snapshot", {})
        if INFO in snap:
            return dict(json.loads(base64.b64decode(snap[INFO])))
    raise DatasetError(f"{root}: meta/info.json is unreadable and no commit holds a copy; "
                       "this is not a dataset sherlearn can repair")


def _recorded_sizes(side: dict[str, Any] | None) -> dict[str, int | None]:
    sizes: dict[str, int | None] = {}
    for key in ("previous", "commit"):  # the latest commit's sizes win
        if side and side.get(key):
            sizes.update(commit_files(side[key]))
    return sizes


def _intact(root: Path, rel: str, sizes: dict[str, int | None]) -> bool:
    p = root / rel
    if not p.is_file():
        return False
    size = sizes.get(rel)
    if size is not None and p.stat().st_size != size:
        return False
    return not rel.endswith(".parquet") or parquet_rows(p) is not None


def _episode_rows(root: Path, intact: set[str]) -> tuple[dict[int, dict[str, Any]],
                                                         dict[str, list[int]]]:
    """Episode metadata rows of the intact episode-metadata files, by episode index; and which
    episodes each file holds."""
    import pyarrow.parquet as pq

    rows: dict[int, dict[str, Any]] = {}
    holds: dict[str, list[int]] = {}
    for rel in sorted(r for r in intact if r.startswith("meta/episodes/")):
        table = pq.read_table(root / rel)
        holds[rel] = [int(e) for e in table.column("episode_index").to_pylist()]
        for row in table.to_pylist():
            rows.setdefault(int(row["episode_index"]), {**row, "_file": rel})
    return rows, holds


def _kept_run(root: Path, info: dict[str, Any], rows: dict[int, dict[str, Any]],
              intact: set[str]) -> tuple[int, int, str]:
    """(m, frames, why episode m is not kept)."""
    data_path = info["data_path"]
    video_keys = [k for k, ft in info["features"].items() if ft["dtype"] == "video"]
    frames = 0
    m = 0
    while True:
        row = rows.get(m)
        if row is None:
            return m, frames, "its metadata row is missing or damaged"
        rel = data_path.format(chunk_index=row["data/chunk_index"],
                               file_index=row["data/file_index"])
        if rel not in intact:
            return m, frames, f"{rel} is missing, truncated or corrupt"
        if int(row["dataset_from_index"]) != frames:
            return m, frames, (f"it starts at frame {row['dataset_from_index']}, not "
                               f"{frames}")
        for key in video_keys:
            vrel = info["video_path"].format(video_key=key,
                                             chunk_index=row[f"videos/{key}/chunk_index"],
                                             file_index=row[f"videos/{key}/file_index"])
            if vrel not in intact:
                return m, frames, f"{vrel} is missing or truncated"
        frames = int(row["dataset_to_index"])
        m += 1


def _plan_files(root: Path, info: dict[str, Any], kept_rows: list[dict[str, Any]],
                holds: dict[str, list[int]], on_disk: dict[str, int], plan: Plan) -> None:
    """Files to keep, rewrite (holding kept and dropped rows), or move to the backup."""
    keep_data = {info["data_path"].format(chunk_index=r["data/chunk_index"],
                                          file_index=r["data/file_index"]) for r in kept_rows}
    keep_video = {info["video_path"].format(video_key=k, chunk_index=r[f"videos/{k}/chunk_index"],
                                            file_index=r[f"videos/{k}/file_index"])
                  for r in kept_rows for k, ft in info["features"].items()
                  if ft["dtype"] == "video"}
    keep_meta = {r["_file"] for r in kept_rows}
    plan.rewrite = [rel for rel in sorted(keep_meta) if max(holds[rel]) >= plan.m]
    plan.rewrite += [rel for rel in sorted(keep_data)
                     if (parquet_rows(root / rel) or 0) > _rows_below(root / rel, plan.frames)]
    plan.move = [rel for rel in on_disk if rel not in keep_data | keep_meta | keep_video]
    for rel in plan.move:
        plan.lines.append(f"moving {rel} to the backup")
    for rel in plan.rewrite:
        plan.lines.append(f"rewriting {rel} without the rows of dropped episodes (original in "
                          "the backup)")


def _rows_below(path: Path, limit: int) -> int:
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    index = pq.read_table(path, columns=["index"]).column("index")
    return int(pc.sum(pc.less(index, limit)).as_py() or 0)


def _plan_small_files(root: Path, side: dict[str, Any] | None, info: dict[str, Any],
                      intact: set[str], kept_rows: list[dict[str, Any]], plan: Plan) -> None:
    """info.json, stats.json, tasks.parquet: the last commit's bytes where it is the state
    kept, else rebuilt."""
    commit = (side or {}).get("commit") or {}
    same = (plan.m == int(commit.get("total_episodes", -1))
            and all(rel in intact for rel in commit_files(commit)))
    if same:
        plan.new_small = {rel: base64.b64decode(v) for rel, v in commit["snapshot"].items()}
    else:
        plan.new_small = _rebuilt_small_files(root, commit, info, kept_rows, plan)
    for rel, data in plan.new_small.items():
        p = root / rel
        if not p.exists() or p.read_bytes() != data:
            plan.lines.append(f"writing {rel} ({plan.m} episodes)")


def _rebuilt_small_files(root: Path, commit: dict[str, Any], info: dict[str, Any],
                         kept_rows: list[dict[str, Any]], plan: Plan) -> dict[str, bytes]:
    """info.json for the kept episodes, stats aggregated from their own, tasks.parquet from
    the last commit where the one on disk is unreadable."""
    from lerobot.datasets.utils import serialize_dict

    m = plan.m
    info = {**info, "total_episodes": m, "total_frames": plan.frames,
            "splits": {"train": f"0:{m}"}}
    new_small = {INFO: json.dumps(info, indent=4, ensure_ascii=False).encode()}
    if kept_rows:
        stats = serialize_dict(_stats_of(kept_rows))
        new_small["meta/stats.json"] = json.dumps(stats, indent=4,
                                                  ensure_ascii=False).encode()
    elif (root / "meta/stats.json").exists():  # no episode: no stats (lerobot starts anew)
        plan.move.append("meta/stats.json")
        plan.lines.append("moving meta/stats.json to the backup")
    tasks = root / "meta/tasks.parquet"
    if parquet_rows(tasks) is None and "meta/tasks.parquet" in commit.get("snapshot", {}):
        new_small["meta/tasks.parquet"] = base64.b64decode(
            commit["snapshot"]["meta/tasks.parquet"])
    return new_small


def _stats_of(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Dataset stats from the episodes' own (lerobot's ``aggregate_stats``)."""
    import numpy as np
    from lerobot.datasets.compute_stats import aggregate_stats

    per_episode = []
    for row in rows:
        stats: dict[str, dict[str, Any]] = {}
        for key, value in row.items():
            if key.startswith("stats/") and value is not None:
                feat, stat = key[len("stats/"):].rsplit("/", 1)
                stats.setdefault(feat, {})[stat] = np.asarray(value)
        per_episode.append(stats)
    return dict(aggregate_stats(per_episode))
