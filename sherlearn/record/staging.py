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
interrupted save (every file of it is staged or in place); :func:`inspect` says what is damaged
(both in :mod:`sherlearn.record.integrity`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from sherlearn.record import files
from sherlearn.record.files import SNAPSHOT_FILES, STAGE, b64, fsync_dir, fsync_file, rank

__all__ = ["STAGE", "Stage"]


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
        files.test_hook(f"write {rel}")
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
        new = self._replacements()
        old = {mod: {name: getattr(mod, name) for name in names} for mod, names in new.items()}
        _set_all(new)
        try:
            yield
        finally:
            _set_all(old)

    def _replacements(self) -> dict[Any, dict[str, Any]]:
        """lerobot module -> {name: the staging stand-in} for :meth:`patched`."""
        from lerobot.datasets import dataset_metadata as meta
        from lerobot.datasets import dataset_writer as writer
        from lerobot.datasets.utils import DEFAULT_TASKS_PATH, INFO_PATH, STATS_PATH

        pq = writer.pq
        return {
            meta: {
                "write_info": self._staged_json(meta.write_info, INFO_PATH),
                "write_stats": self._staged_json(meta.write_stats, STATS_PATH),
                "write_tasks": self._staged_json(meta.write_tasks, DEFAULT_TASKS_PATH),
                "pq": self._parquet(pq),
                "get_file_size_in_mb": self._size_mb(meta.get_file_size_in_mb),
                "get_video_info": self._video_info(meta.get_video_info)},
            writer: {
                "write_info": self._staged_json(writer.write_info, INFO_PATH),
                "pq": self._parquet(pq),
                "get_file_size_in_mb": self._size_mb(writer.get_file_size_in_mb),
                "shutil": self._shutil(),
                "concatenate_video_files": self._concatenate(writer.concatenate_video_files)}}

    def _staged_json(self, fn: Callable[..., None], rel: str) -> Callable[..., None]:
        """lerobot's ``write_info``/``write_stats``/``write_tasks``, writing into the stage."""
        def write(obj: Any, local_dir: Path) -> None:
            if self._rel(Path(local_dir) / rel) != rel:
                return fn(obj, local_dir)
            self.target(self.root / rel)
            return fn(obj, self.dir)
        return write

    def _parquet(self, pq: Any) -> _Proxy:
        """``pyarrow.parquet`` whose ``ParquetWriter`` writes into the stage."""
        def writer(where: Any, *args: Any, **kwargs: Any) -> Any:
            return pq.ParquetWriter(self.target(where), *args, **kwargs)
        return _Proxy(pq, ParquetWriter=writer)

    def _size_mb(self, fn: Callable[[Path], float]) -> Callable[[Path], float]:
        return lambda path: fn(self.current(path))

    def _shutil(self) -> _Proxy:
        """``shutil`` whose ``move`` moves into the stage."""
        def move(src: Any, dst: Any, *args: Any, **kwargs: Any) -> Any:
            return shutil.move(src, str(self.target(dst)), *args, **kwargs)
        return _Proxy(shutil, move=move)

    def _video_info(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def staged_video_info(path: Path, *args: Any, **kwargs: Any) -> Any:
            return fn(self.current(path), *args, **kwargs)
        return staged_video_info

    def _concatenate(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        def concatenate(inputs: list[Any], output: Path, *args: Any, **kwargs: Any) -> Any:
            inputs = [self.current(p) for p in inputs]
            return fn(inputs, self.target(output), *args, **kwargs)
        return concatenate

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
        files.test_hook("publish")
        for path in self.staged.values():
            fsync_file(path)
        write_sidecar()
        self.publishing = True
        files.test_hook("sidecar written")
        folders = set()
        for rel in sorted(self.staged, key=lambda r: (rank(r), r)):
            files.test_hook(f"replace {rel}")
            final = self.root / rel
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.staged[rel], final)
            folders.add(final.parent)
        for folder in folders:
            fsync_dir(folder)
        self.publishing = False
        self.discard()
        files.test_hook("published")

    def discard(self) -> None:
        """Forget what is staged (files and folder), unless a publish has begun: then its
        files stay for :func:`settle` to complete."""
        self.staged.clear()
        if not self.publishing and self.dir.exists():
            shutil.rmtree(self.dir)


def _set_all(values: Mapping[Any, Mapping[str, Any]]) -> None:
    for mod, names in values.items():
        for name, value in names.items():
            setattr(mod, name, value)
