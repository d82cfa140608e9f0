"""Atomic saves over lerobot's writer, and what a dataset on disk is: intact, interrupted, damaged.

One save (or one group of ``checkpoint_every`` saves)::

    lerobot save_episode (+ close / finalize), inside Stage.patched():
        every file lerobot writes under the dataset goes to <root>/.sherlearn-stage/<same path>
        (tasks.parquet, data/*/file-N.parquet, meta/episodes/*/file-N.parquet, info.json,
        stats.json, videos)                                  lerobot never reads that folder
    Stage.publish():
        fsync every staged file
        meta/sherlearn.json: commit = the new state, previous = the last one   (os.replace)
        os.replace  tasks.parquet, data files, episode-metadata files, videos, stats.json
        os.replace  meta/info.json                                          <- commit point
        fsync the folders

What a plain ``LeRobotDataset(repo_id, root=...)`` reads (lerobot 0.6.1, ``dataset_metadata``
``_load_metadata`` and ``dataset_reader.try_load``): ``meta/info.json`` (total_episodes,
total_frames, total_tasks, features), ``meta/tasks.parquet``, every ``meta/episodes/*/*.parquet``,
``meta/stats.json``, every ``data/*/*.parquet``; it needs the data to hold episodes
``0..total_episodes-1`` and every episode's metadata row. So the new episode's files are renamed
in before the info.json that counts them: killed before the commit point, the dataset loads
with the episodes committed before (the new files are present but not counted: ``len(ds)`` and
indexing stop before them); after it, with the new one. :func:`settle` completes such an
interrupted save (every file of it is staged or in place); :func:`inspect` says what is damaged.

``SHERLEARN_TEST_SAVE_TRACE`` (a file) and ``SHERLEARN_TEST_SAVE_PAUSE_S`` are a test hook: each
step of a save appends a line to the file, then pauses (tests/test_record_kill.py).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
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


def _rank(rel: str) -> int:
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


# ---------------------------------------------------------------------------- staging
class _Proxy:
    """Stands for a module inside lerobot's writer modules; ``overrides`` first, else the module."""

    def __init__(self, module: Any, **overrides: Any) -> None:
        self._module = module
        self.__dict__.update(overrides)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


class Stage:
    """Where lerobot's writes of one save go until :meth:`publish` renames them into the dataset.

    Args:
        root: the dataset folder (lerobot's ``root``).
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(os.path.abspath(root))
        self.dir = self.root / STAGE
        self.staged: dict[str, Path] = {}  # path in the dataset -> staged file
        self.publishing = False  # the sidecar names the staged state: keep it for settle()

    def _rel(self, path: str | Path) -> str | None:
        p = Path(os.path.abspath(path))
        if p == self.root or self.root not in p.parents or self.dir in p.parents:
            return None
        return p.relative_to(self.root).as_posix()

    def target(self, final: str | Path) -> Path:
        """Where lerobot writes ``final`` now: its staged path (a path outside the dataset is
        left as is)."""
        rel = self._rel(final)
        if rel is None:
            return Path(final)
        test_hook(f"write {rel}")
        staged = self.dir / rel
        staged.parent.mkdir(parents=True, exist_ok=True)
        self.staged[rel] = staged
        return staged

    def current(self, final: str | Path) -> Path:
        """Where the latest bytes of ``final`` are: staged in this save, or in the dataset."""
        rel = self._rel(final)
        if rel is not None and rel in self.staged and self.staged[rel].exists():
            return self.staged[rel]
        return Path(final)

    @staticmethod
    def missing_hooks() -> list[str]:
        """The lerobot names :meth:`patched` replaces that this lerobot lacks (empty: all
        there)."""
        from lerobot.datasets import dataset_metadata, dataset_writer

        want = {dataset_metadata: ("write_info", "write_stats", "write_tasks", "pq",
                                   "get_file_size_in_mb", "get_video_info"),
                dataset_writer: ("write_info", "pq", "get_file_size_in_mb", "shutil",
                                 "concatenate_video_files")}
        return [f"{mod.__name__}.{name}" for mod, names in want.items() for name in names
                if not hasattr(mod, name)]

    @contextlib.contextmanager
    def patched(self) -> Iterator[None]:
        """lerobot's writers write under :attr:`dir` while this is open (their own code runs:
        only the paths differ)."""
        from lerobot.datasets import dataset_metadata, dataset_writer
        from lerobot.datasets.utils import DEFAULT_TASKS_PATH, INFO_PATH, STATS_PATH

        def staged_json(fn: Callable[..., None], rel: str) -> Callable[..., None]:
            def write(obj: Any, local_dir: Path) -> None:
                if self._rel(Path(local_dir) / rel) != rel:
                    return fn(obj, local_dir)
                self.target(self.root / rel)
                return fn(obj, self.dir)
            return write

        def writer(where: Any, *args: Any, **kwargs: Any) -> Any:
            return pq.ParquetWriter(self.target(where), *args, **kwargs)

        def size_mb(fn: Callable[[Path], float]) -> Callable[[Path], float]:
            return lambda path: fn(self.current(path))

        def move(src: Any, dst: Any, *args: Any, **kwargs: Any) -> Any:
            return shutil.move(src, str(self.target(dst)), *args, **kwargs)

        concat = dataset_writer.concatenate_video_files
        video_info = dataset_metadata.get_video_info

        def staged_video_info(path: Path, *args: Any, **kwargs: Any) -> Any:
            return video_info(self.current(path), *args, **kwargs)

        def concatenate(inputs: list[Any], output: Path, *args: Any, **kwargs: Any) -> Any:
            inputs = [self.current(p) for p in inputs]
            return concat(inputs, self.target(output), *args, **kwargs)

        pq = dataset_writer.pq
        new = {
            dataset_metadata: {
                "write_info": staged_json(dataset_metadata.write_info, INFO_PATH),
                "write_stats": staged_json(dataset_metadata.write_stats, STATS_PATH),
                "write_tasks": staged_json(dataset_metadata.write_tasks, DEFAULT_TASKS_PATH),
                "pq": _Proxy(pq, ParquetWriter=writer),
                "get_file_size_in_mb": size_mb(dataset_metadata.get_file_size_in_mb),
                "get_video_info": staged_video_info},
            dataset_writer: {
                "write_info": staged_json(dataset_writer.write_info, INFO_PATH),
                "pq": _Proxy(pq, ParquetWriter=writer),
                "get_file_size_in_mb": size_mb(dataset_writer.get_file_size_in_mb),
                "shutil": _Proxy(shutil, move=move),
                "concatenate_video_files": concatenate}}
        old = {mod: {name: getattr(mod, name) for name in names} for mod, names in new.items()}
        for mod, names in new.items():
            for name, value in names.items():
                setattr(mod, name, value)
        try:
            yield
        finally:
            for mod, names in old.items():
                for name, value in names.items():
                    setattr(mod, name, value)

    def snapshot(self, base: Mapping[str, str]) -> dict[str, str]:
        """``base`` (rel -> base64) with the staged info.json, stats.json, tasks.parquet."""
        out = dict(base)
        for rel in SNAPSHOT_FILES:
            if rel in self.staged:
                out[rel] = b64(self.staged[rel].read_bytes())
        return out

    def sizes(self) -> dict[str, int]:
        """Sizes of the staged data, episode-metadata and video files [bytes]."""
        return {rel: p.stat().st_size for rel, p in self.staged.items()
                if rel.split("/")[0] in ("data", "videos") or rel.startswith("meta/episodes/")}

    def publish(self, write_sidecar: Callable[[], None]) -> None:
        """fsync the staged files, write the sidecar, rename them in (info.json last)."""
        test_hook("publish")
        for path in self.staged.values():
            fsync_file(path)
        write_sidecar()
        self.publishing = True
        test_hook("sidecar written")
        folders = set()
        for rel in sorted(self.staged, key=lambda r: (_rank(r), r)):
            test_hook(f"replace {rel}")
            final = self.root / rel
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.staged[rel], final)
            folders.add(final.parent)
        for folder in folders:
            fsync_dir(folder)
        self.publishing = False
        self.discard()
        test_hook("published")

    def discard(self) -> None:
        """Forget what is staged (files and folder), unless a publish has begun: then its
        files stay for :func:`settle` to complete."""
        self.staged.clear()
        if not self.publishing and self.dir.exists():
            shutil.rmtree(self.dir)


# ---------------------------------------------------------------------------- inspection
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


def parquet_rows(path: Path) -> int | None:
    """Rows of a parquet file, or None when its footer cannot be read (truncated, corrupt)."""
    import pyarrow.parquet as pq

    try:
        return int(pq.read_metadata(path).num_rows)
    except Exception:  # noqa: BLE001 - pyarrow raises several types
        return None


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
    previous = (side or {}).get("previous") or None
    on_disk = file_sizes(root)
    if commit is None:  # a plain LeRobot dataset (or sherlearn's before its first commit)
        if info is None:
            return DatasetState(0, 0, tuple(damage), False)
        listed = dict.fromkeys(on_disk)
        want_eps, want_frames = int(info["total_episodes"]), int(info["total_frames"])
        pending = None
    else:
        now = b64(data) if data is not None else None
        pending = None
        if now == commit["snapshot"].get(INFO):
            listed = commit_files(commit)
        elif previous and now == previous["snapshot"].get(INFO):
            listed, pending = commit_files(previous), commit
        else:
            if not problem:
                damage.append(f"{INFO} is not the one last saved (edited, or a save killed "
                              "before sherlearn's saves were atomic)")
            listed = commit_files(commit)
        in_force = previous if pending else commit
        assert in_force is not None
        want_eps, want_frames = int(in_force["total_episodes"]), int(in_force["total_frames"])
        for rel in ("meta/stats.json", "meta/tasks.parquet"):
            p = root / rel
            have = b64(p.read_bytes()) if p.exists() else None
            ok = {in_force["snapshot"].get(rel)}
            if pending:
                ok.add(pending["snapshot"].get(rel))
            if have not in ok:
                damage.append(f"{rel} is {'missing' if have is None else 'not the one saved'}")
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
    extra = set(on_disk) - set(listed) - set(commit_files(pending) if pending else {})
    damage += [f"file {rel} belongs to no saved episode" for rel in sorted(extra)]
    if not damage and info is not None:
        if rows["data"] != want_frames:
            damage.append(f"data files hold {rows['data']} frames, {INFO} says {want_frames}")
        if rows["meta"] != want_eps:
            damage.append(f"episode metadata holds {rows['meta']} episodes, {INFO} says "
                          f"{want_eps}")
    if pending is not None:  # every file of the interrupted save: in place or staged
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
    return DatasetState(want_eps, want_frames, tuple(damage), pending is not None)


def settle(root: Path, side: Mapping[str, Any] | None, state: DatasetState) -> list[str]:
    """Complete an interrupted save (rename its staged files in, info.json last); remove
    staged files no commit names and lerobot's temporary folders (``images/``, ``tmp*/``).
    Only for a dataset without damage. Returns what was done."""
    root = Path(root)
    done = []
    stage = root / STAGE
    if state.interrupted:
        assert side is not None and not state.damage
        test_hook("settle")
        staged = sorted((p.relative_to(stage).as_posix() for p in stage.rglob("*")
                         if p.is_file()), key=lambda r: (_rank(r), r)) if stage.exists() else []
        want = set(commit_files(side["commit"])) | set(SNAPSHOT_FILES)
        for rel in staged:
            if rel in want:
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / rel, root / rel)
        for rel in {str(Path(r).parent) for r in staged}:
            if (root / rel).is_dir():
                fsync_dir(root / rel)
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
