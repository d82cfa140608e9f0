"""What a dataset on disk is: intact, interrupted (a save killed before its commit point), damaged.

:func:`inspect` checks every file a plain ``LeRobotDataset`` load reads against the sidecar's
last commit (see :mod:`sherlearn.record.staging` for the order a save writes them in);
:func:`settle` completes an interrupted save and removes what a killed save left behind.
Damage only ``sherlearn repair`` (:mod:`sherlearn.record.repair`) resolves.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sherlearn.record import files
from sherlearn.record.files import (
    INFO,
    SNAPSHOT_FILES,
    STAGE,
    b64,
    commit_files,
    file_sizes,
    fsync_dir,
    parquet_rows,
    rank,
)


@dataclass(frozen=True)
class DatasetState:
    """What is on disk.

    Attributes:
        episodes, frames: what the dataset holds as committed (plain lerobot counts these).
        damage: problems only ``sherlearn repair`` resolves (empty: none).
        interrupted: a save was killed between writing the sidecar and renaming info.json in;
            its files are staged or in place, and not counted. :func:`settle` completes it.
    """

    episodes: int
    frames: int
    damage: tuple[str, ...]
    interrupted: bool


@dataclass
class _Expected:
    """What the files should be: those listed (rel -> size), the counts in force, and the
    commit of an interrupted save (None: none)."""

    listed: dict[str, int | None]
    episodes: int
    frames: int
    pending: Mapping[str, Any] | None = None


def _read_info(root: Path) -> tuple[bytes | None, dict[str, Any] | None, str | None]:
    path = root / INFO
    if not path.exists():
        return None, None, f"{INFO} is missing"
    data = path.read_bytes()
    try:
        info = json.loads(data)
        int(info["total_episodes"]), int(info["total_frames"])
    except (ValueError, KeyError, TypeError) as err:
        return data, None, f"{INFO} is corrupt ({type(err).__name__})"
    return data, info, None


def inspect(root: Path, side: Mapping[str, Any] | None) -> DatasetState:
    """Check every file a load reads against the sidecar's commit (or, without one, against
    info.json): present, the recorded size, a readable parquet footer, rows that add up."""
    root = Path(root)
    data, info, problem = _read_info(root)
    damage = [problem] if problem else []
    commit = (side or {}).get("commit") or None
    on_disk = file_sizes(root)
    if commit is None:  # a plain LeRobot dataset (or sherlearn's before its first commit)
        if info is None:
            return DatasetState(0, 0, tuple(damage), False)
        want = _Expected(dict.fromkeys(on_disk), int(info["total_episodes"]),
                         int(info["total_frames"]))
    else:
        want = _against_commit(root, side or {}, data, problem is not None, damage)
    rows = _check_listed(root, want.listed, on_disk, damage)
    pending = want.pending
    extra = set(on_disk) - set(want.listed) - set(commit_files(pending) if pending else {})
    damage += [f"file {rel} belongs to no saved episode" for rel in sorted(extra)]
    if not damage and info is not None:
        if rows["data"] != want.frames:
            damage.append(f"data files hold {rows['data']} frames, {INFO} says {want.frames}")
        if rows["meta"] != want.episodes:
            damage.append(f"episode metadata holds {rows['meta']} episodes, {INFO} says "
                          f"{want.episodes}")
    if pending is not None:  # every file of the interrupted save: in place or staged
        _check_pending(root, pending, want.listed, damage)
    return DatasetState(want.episodes, want.frames, tuple(damage), pending is not None)


def _against_commit(root: Path, side: Mapping[str, Any], data: bytes | None, info_bad: bool,
                    damage: list[str]) -> _Expected:
    """Which commit info.json is (the last, or the one before with the last interrupted), and
    the small files it names."""
    commit, previous = side["commit"], side.get("previous") or None
    now = b64(data) if data is not None else None
    pending = None
    if now == commit["snapshot"].get(INFO):
        listed = commit_files(commit)
    elif previous and now == previous["snapshot"].get(INFO):
        listed, pending = commit_files(previous), commit
    else:
        if not info_bad:
            damage.append(f"{INFO} is not the one last saved (edited, or a save killed "
                          "before sherlearn's saves were atomic)")
        listed = commit_files(commit)
    in_force = previous if pending else commit
    assert in_force is not None
    for rel in ("meta/stats.json", "meta/tasks.parquet"):
        p = root / rel
        have = b64(p.read_bytes()) if p.exists() else None
        ok = {in_force["snapshot"].get(rel)}
        if pending:
            ok.add(pending["snapshot"].get(rel))
        if have not in ok:
            damage.append(f"{rel} is {'missing' if have is None else 'not the one saved'}")
    return _Expected(listed, int(in_force["total_episodes"]), int(in_force["total_frames"]),
                     pending)


def _check_listed(root: Path, listed: Mapping[str, int | None], on_disk: Mapping[str, int],
                  damage: list[str]) -> dict[str, int]:
    """Each listed file present, of its size, with a parquet footer; the rows they hold."""
    rows = {"data": 0, "meta": 0}
    for rel, size in listed.items():
        if rel not in on_disk:
            damage.append(f"file {rel} is missing")
            continue
        if size is not None and on_disk[rel] != size:
            damage.append(f"{rel} is {on_disk[rel]} bytes, {size} when saved (truncated?)")
            continue
        if rel.endswith(".parquet"):
            n = parquet_rows(root / rel)
            if n is None:
                damage.append(f"{rel} is truncated or corrupt (no parquet footer)")
            else:
                rows["data" if rel.startswith("data/") else "meta"] += n
    return rows


def _check_pending(root: Path, pending: Mapping[str, Any], listed: Mapping[str, int | None],
                   damage: list[str]) -> None:
    """Every file of the interrupted save is in place or staged, with its size or bytes."""
    for rel, size in commit_files(pending).items():
        if rel in listed:
            continue
        p = root / rel if (root / rel).exists() else root / STAGE / rel
        if not p.exists() or (size is not None and p.stat().st_size != size):
            damage.append(f"the interrupted save lacks {rel}")
    for rel in SNAPSHOT_FILES:
        want = pending["snapshot"].get(rel)
        p = root / rel
        if want is not None and not (p.exists() and b64(p.read_bytes()) == want):
            staged = root / STAGE / rel
            if not (staged.exists() and b64(staged.read_bytes()) == want):
                damage.append(f"the interrupted save lacks {rel}")


def settle(root: Path, side: Mapping[str, Any] | None, state: DatasetState) -> list[str]:
    """Complete an interrupted save (rename its staged files in, info.json last); remove
    staged files no commit names and lerobot's temporary folders (``images/``, ``tmp*/``).
    Only for a dataset without damage. Returns what was done."""
    root = Path(root)
    done = []
    stage = root / STAGE
    if state.interrupted:
        assert side is not None and not state.damage
        _complete(root, side)
        n = int(side["commit"]["total_episodes"])
        done.append(f"completed a save killed before its commit point: {n} episode(s)")
    if stage.exists():
        shutil.rmtree(stage)
        if not done:
            done.append(f"removed {STAGE}/ (files of a save killed before they were used)")
    # lerobot's temporary files of an episode a kill cut off (staged camera frames, video
    # encoding folders); left, the next episode's video would pick up its frames
    for d in [root / "images", *sorted(root.glob("tmp*"))]:
        if d.is_dir():
            shutil.rmtree(d)
            done.append(f"removed {d.name}/ (lerobot's temporary files of an unsaved episode)")
    return done


def _complete(root: Path, side: Mapping[str, Any]) -> None:
    """Rename the interrupted save's staged files in, in a save's order (info.json last)."""
    stage = root / STAGE
    files.test_hook("settle")
    staged = sorted((p.relative_to(stage).as_posix() for p in stage.rglob("*")
                     if p.is_file()), key=lambda r: (rank(r), r)) if stage.exists() else []
    want = set(commit_files(side["commit"])) | set(SNAPSHOT_FILES)
    for rel in staged:
        if rel in want:
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, root / rel)
    for rel in {str(Path(r).parent) for r in staged}:
        if (root / rel).is_dir():
            fsync_dir(root / rel)
