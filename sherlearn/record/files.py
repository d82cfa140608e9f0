"""The files of a dataset on disk: their names, the rename order of a save, durable writes.

Shared by the stage (:mod:`sherlearn.record.staging`), the inspection
(:mod:`sherlearn.record.integrity`), the writer and ``sherlearn repair``.

``SHERLEARN_TEST_SAVE_TRACE`` (a file) and ``SHERLEARN_TEST_SAVE_PAUSE_S`` are a test hook: each
step of a save appends a line to the file, then pauses (tests/test_record_kill.py). Callers
call it as ``files.test_hook(...)``, so a test replaces it in one place.
"""

from __future__ import annotations

import base64
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

STAGE = ".sherlearn-stage"
INFO = "meta/info.json"
SNAPSHOT_FILES = (INFO, "meta/stats.json", "meta/tasks.parquet")
TRACKED_DIRS = ("data", "meta/episodes", "videos")
# rename order of a publish: what info.json refers to first, info.json last
_ORDER = ("meta/tasks.parquet", "data/", "meta/episodes/", "videos/", "meta/stats.json", INFO)


def test_hook(step: str) -> None:
    """Trace a save step and pause (no-op unless the two test variables are set)."""
    trace = os.environ.get("SHERLEARN_TEST_SAVE_TRACE")
    if not trace:
        return
    with open(trace, "a") as fh:
        fh.write(f"{step}\n")
    time.sleep(float(os.environ.get("SHERLEARN_TEST_SAVE_PAUSE_S", "0")))


def rank(rel: str) -> int:
    """Where ``rel`` comes in the rename order of a save (info.json last)."""
    for i, key in enumerate(_ORDER):
        if rel == key or (key.endswith("/") and rel.startswith(key)):
            return i
    return len(_ORDER) - 2  # anything else lerobot may write: before info.json


def fsync_file(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """``data`` to ``path`` through a temporary file, fsync'ed, then ``os.replace``."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def file_sizes(root: Path) -> dict[str, int]:
    """Data, episode-metadata and video files under ``root``, with their sizes [bytes]."""
    out = {}
    for d in TRACKED_DIRS:
        base = root / d
        if base.is_dir():
            out.update({p.relative_to(root).as_posix(): p.stat().st_size
                        for p in base.rglob("*") if p.is_file()})
    return dict(sorted(out.items()))


def commit_files(commit: Mapping[str, Any]) -> dict[str, int | None]:
    """rel -> size of a commit (sizes unknown, None, in sidecars written before sizes were)."""
    files = commit.get("files", {})
    if isinstance(files, list):
        return dict.fromkeys(files)
    return dict(files)


def disk_commit(root: Path, episodes: int, frames: int) -> dict[str, Any]:
    """A sidecar commit of the dataset as it is on disk: counts, file sizes, small files."""
    return {
        "total_episodes": episodes,
        "total_frames": frames,
        "files": file_sizes(root),
        "snapshot": {rel: b64((root / rel).read_bytes()) for rel in SNAPSHOT_FILES
                     if (root / rel).exists()},
    }


def parquet_rows(path: Path) -> int | None:
    """Rows of a parquet file, or None when its footer cannot be read (truncated, corrupt)."""
    import pyarrow.parquet as pq

    try:
        return int(pq.read_metadata(path).num_rows)
    except Exception:  # noqa: BLE001 - pyarrow raises several types
        return None
