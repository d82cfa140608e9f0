"""How the writer drives lerobot's own ``LeRobotDataset``: quietly, with its writers closed in
place where it can, reopened in the background where it must be, Ctrl-C held during a save.

How the episode files are closed, by default (``checkpoint_every=1``) after every saved episode:

- state-only datasets: one data file and one episode-metadata file per episode (the dataset's
  ``data_files_size_in_mb`` is set to :data:`~sherlearn.record.spec.ONE_FILE_PER_EPISODE_MB`, so
  lerobot's own file-rotation rule starts a new file at every episode); after the save,
  lerobot's two writers are closed (``DatasetWriter.close_writer``,
  ``LeRobotDatasetMetadata._close_writer``) and the same ``LeRobotDataset`` goes on with the
  next episode, in a new file. No reopen.
- datasets with images or video (or a lerobot without those two methods): the dataset is
  finalized and the next episode reopens it with ``LeRobotDataset.resume`` (~0.5 s of metadata
  loading, which :class:`Reopener` moves to a background thread). lerobot appends a video
  episode to the last mp4 file; staged, that is a new copy renamed over the old one.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sherlearn.errors import DatasetError
from sherlearn.record.spec import ONE_FILE_PER_EPISODE_MB, state_only
from sherlearn.record.staging import Stage

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset


def quiet_lerobot() -> None:
    """Offline hub, no torchcodec traceback, no ``datasets`` progress bars."""
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # lerobot logs a long traceback when torchcodec cannot load; pyav is used instead.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    with contextlib.suppress(Exception):
        import datasets

        datasets.disable_progress_bars()


def require_stage_hooks() -> None:
    """DatasetError unless this lerobot has every name :meth:`Stage.patched` replaces."""
    if missing := Stage.missing_hooks():
        import lerobot

        raise DatasetError(f"atomic saves need lerobot 0.6.1's writer; lerobot "
                           f"{getattr(lerobot, '__version__', '?')} lacks "
                           f"{', '.join(missing)}: pip install 'lerobot==0.6.1'")


@contextlib.contextmanager
def defer_sigint() -> Iterator[None]:
    """Hold Ctrl-C while lerobot writes an episode; re-raise it afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda sig, frame: caught.append(sig))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


def one_file_per_episode(ds: LeRobotDataset) -> bool:
    return float(ds.meta.info.data_files_size_in_mb) <= ONE_FILE_PER_EPISODE_MB


def can_close_in_place(ds: LeRobotDataset) -> bool:
    """Whether the episode files of ``ds`` can be closed without finalizing it (see module doc):
    a state-only dataset with one file per episode, and a lerobot with the two close methods."""
    writer = getattr(ds, "writer", None)
    return (state_only(ds.meta.features) and one_file_per_episode(ds)
            and callable(getattr(writer, "close_writer", None))
            and callable(getattr(ds.meta, "_close_writer", None)))


def close_in_place(ds: LeRobotDataset) -> None:
    """Write the footers of the episode's data and metadata files; ``ds`` stays open."""
    assert ds.writer is not None
    ds.writer.close_writer()
    ds.meta._close_writer()


class Reopener:
    """Reopens a dataset (``LeRobotDataset.resume``, ~0.3-1 s of metadata loading) in a
    background thread while the next episode starts; :meth:`result` waits for it."""

    def __init__(self, repo_id: str, root: Path) -> None:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        self._root = root
        self._box: dict[str, Any] = {}

        def work() -> None:
            try:
                self._box["ds"] = LeRobotDataset.resume(repo_id, root=root)
            except BaseException as err:  # noqa: BLE001 - re-raised in result()
                self._box["err"] = err

        self._thread = threading.Thread(target=work, name="sherlearn-reopen", daemon=True)
        self._thread.start()

    def running(self) -> bool:
        return self._thread.is_alive()

    def result(self) -> LeRobotDataset:
        """The reopened dataset (waits for it); DatasetError when the reopen failed."""
        self._thread.join()
        if "err" in self._box:
            err = self._box["err"]
            raise DatasetError(f"cannot reopen {self._root}: {type(err).__name__}: {err}")
        ds: LeRobotDataset = self._box["ds"]
        return ds
