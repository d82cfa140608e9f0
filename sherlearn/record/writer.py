"""A thin, crash-safe writer over lerobot's own ``LeRobotDataset`` (v3.0).

    add_frame* -> save_episode(condition) -> [finalize + commit]      (one saved episode)
    add_frame* -> discard_episode()                                   (re-record / interrupted)

The dataset on disk is always a plain LeRobot v3.0 dataset that
``LeRobotDataset(repo_id, root=DIR)`` loads unchanged; beside it, ``meta/sherlearn.json``
(:mod:`sherlearn.record.sidecar`) holds each saved episode's condition and the last commit.

Crash safety: every save is atomic (:mod:`sherlearn.record.staging`). lerobot's own writer
runs, but every file it writes under the dataset goes to ``<root>/.sherlearn-stage/``; then
the staged files are fsync'ed, the sidecar names the new state, and they are renamed in with
``os.replace``, ``info.json`` last (the commit point). A kill at any moment, inside lerobot's
save or inside the renames, leaves a dataset that plain ``LeRobotDataset`` loads with every
committed episode; before the commit point the new episode's files may be present, and are not
counted. :meth:`EpisodeWriter.resume` completes such a save; it refuses a damaged dataset
(a truncated or missing file, an info.json that is not the one saved) in one line that names
``sherlearn repair`` (:mod:`sherlearn.record.repair`), and writes nothing then.

How episode files are closed between episodes: :mod:`sherlearn.record.lerobot_io`; faster
state-only saves: :mod:`sherlearn.record.fast_save`. Ctrl-C is deferred while an episode is
saved. Heavy imports (lerobot, torch, datasets) happen inside the functions that need them.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.features import LEGACY_STATE_DIM
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.record import files
from sherlearn.record.commit import Commits
from sherlearn.record.fast_save import fast_state_save
from sherlearn.record.integrity import settle
from sherlearn.record.lerobot_io import (
    Reopener,
    can_close_in_place,
    close_in_place,
    defer_sigint,
    one_file_per_episode,
    quiet_lerobot,
    require_stage_hooks,
)
from sherlearn.record.sidecar import (
    damage_message,
    dataset_state,
    new_sidecar,
    read_info,
    read_sidecar,
)
from sherlearn.record.spec import (
    CONDITION_FEATURE,
    CONDITION_KEY,
    DEFAULT_REPO_ID,
    DEFAULT_ROBOT_TYPE,
    LEROBOT_DEFAULT_KEYS,
    ONE_FILE_PER_EPISODE_MB,
    RESUMABLE_WITHOUT,
    STATE_KEY,
    dataset_features,
    legacy_state,
    resume_problems,
    state_only,
)

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset


class EpisodeWriter:
    """Writes episodes into a LeRobot v3.0 dataset through ``LeRobotDataset``; crash-safe.

    Build with :meth:`create` (new dataset) or :meth:`resume` (append). Then per episode:
    :meth:`add_frame` for each frame and :meth:`save_episode` (or :meth:`discard_episode`);
    :meth:`finalize` at the end (also on errors: it never saves a half episode).

    Args (of create/resume):
        checkpoint_every: finalize and commit after every N saved episodes (1: every saved
            episode survives a SIGKILL; larger: faster, a kill loses up to N-1 saved episodes).
        fast_save: for datasets without images, skip lerobot's ``embed_images`` and build the
            episode table from Arrow columns (see :mod:`sherlearn.record.fast_save`).
        prefetch: after each commit, start reopening the dataset in the background (see
            :meth:`prepare_next`, which a caller can also invoke when it knows more episodes
            follow).
    """

    def __init__(self, root: Path, repo_id: str, ds: LeRobotDataset, side: dict[str, Any],
                 checkpoint_every: int, fast_save: bool, prefetch: bool = False) -> None:
        if checkpoint_every < 1:
            raise DatasetError("checkpoint_every must be >= 1")
        self.root = root
        self.repo_id = repo_id
        self._ds: LeRobotDataset | None = ds
        self._commits = Commits(root, side)
        self._checkpoint_every = checkpoint_every
        self._pending: dict[int, dict[str, Any]] = {}  # saved, not yet committed
        self._frames = 0  # frames in the current (unsaved) episode
        self._finalized = False
        feats = ds.meta.features
        self._fast = fast_save and state_only(feats)
        self._close_only = can_close_in_place(ds)
        self.features = {k: v for k, v in feats.items() if k not in LEROBOT_DEFAULT_KEYS}
        self.fps = int(ds.meta.fps)
        self.recovered: list[str] = []
        self._next: Reopener | None = None
        self._prefetch_enabled = prefetch
        self._held: list[dict[str, Any]] = []  # frames added while the dataset reopens
        self._all_features = dict(feats)
        self._drop = frozenset(RESUMABLE_WITHOUT - set(feats))  # optional features this dataset lacks
        self._legacy_state = legacy_state(feats)  # its state is the older 29-element prefix
        self._broken = False  # a save failed half-way: lerobot's state is not the disk's

    # -------------------------------------------------------------- constructors
    @classmethod
    def create(cls, root: str | Path, repo_id: str = DEFAULT_REPO_ID,
               fps: int = CONTROL_RATE_HZ, robot_type: str = DEFAULT_ROBOT_TYPE,
               use_video: bool = False, *, features: dict[str, dict[str, Any]] | None = None,
               video_size: tuple[int, int] = (480, 480), checkpoint_every: int = 1,
               fast_save: bool = True, prefetch: bool = False,
               condition_column: bool = True) -> EpisodeWriter:
        """A new, empty dataset at ``root`` (which must not exist, or be an empty folder).

        ``condition_column``: add :data:`~sherlearn.record.spec.CONDITION_KEY` (each
        episode's condition on its frames, as well as in the sidecar)."""
        root = Path(root)
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise DatasetError(f"{root} already exists; pass --resume to append to it, or "
                               "choose another --root")
        if root.exists():
            root.rmdir()
        if fps < 1:
            raise DatasetError(f"fps must be a positive integer, got {fps}")
        quiet_lerobot()
        require_stage_hooks()
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        feats = features if features is not None else dataset_features(use_video, video_size)
        if condition_column:
            feats = {**feats, CONDITION_KEY: dict(CONDITION_FEATURE)}
        ds = LeRobotDataset.create(
            repo_id=repo_id, fps=fps, root=root, features=feats, robot_type=robot_type,
            use_videos=use_video,
            data_files_size_in_mb=ONE_FILE_PER_EPISODE_MB if state_only(feats) else None)
        writer = cls(root, repo_id, ds, new_sidecar(repo_id), checkpoint_every, fast_save,
                     prefetch)
        writer._commits.commit_as_is()
        return writer

    @classmethod
    def resume(cls, root: str | Path, repo_id: str = DEFAULT_REPO_ID,
               fps: int = CONTROL_RATE_HZ, robot_type: str = DEFAULT_ROBOT_TYPE,
               features: dict[str, dict[str, Any]] | None = None, *,
               checkpoint_every: int = 1, fast_save: bool = True,
               prefetch: bool = False) -> EpisodeWriter:
        """Append to the dataset at ``root``, after checking fps, features and robot type.

        A damaged dataset (a truncated or missing file, an info.json that is not the one
        saved) is refused before anything is written, with a message naming
        ``sherlearn repair``. A save killed before its commit point is completed first
        (:func:`~sherlearn.record.integrity.settle`; what was done is in :attr:`recovered`).
        """
        root = Path(root)
        if not root.exists():
            raise DatasetError(f"cannot resume: no dataset at {root}")
        side, state = dataset_state(root)  # nothing is written before every check has passed
        if state.damage:
            raise DatasetError(f"cannot resume {root}: {damage_message(root, state)}")
        if problems := resume_problems(read_info(root), fps, robot_type, features):
            raise DatasetError(f"cannot resume {root}: " + "; ".join(problems))
        quiet_lerobot()
        require_stage_hooks()
        recovered = settle(root, side, state)
        side = read_sidecar(root)
        if side is None or not side.get("commit"):  # a plain LeRobot dataset: adopt it
            side = new_sidecar(repo_id)
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        try:
            ds = LeRobotDataset.resume(repo_id, root=root)
        except Exception as err:  # noqa: BLE001
            raise DatasetError(f"cannot resume {root}: {type(err).__name__}: {err}") from None
        writer = cls(root, repo_id, ds, side, checkpoint_every, fast_save, prefetch)
        writer.recovered = recovered
        writer._adopt()
        return writer

    def _adopt(self) -> None:
        """A resumed dataset: commit it if it has no commit; new episodes of a state-only
        dataset go in files of their own (e.g. a plain LeRobot dataset, with lerobot's
        default file size; the old files are left as they are)."""
        if not self._commits.any:
            self._commits.commit_as_is()
        ds = self._ds
        assert ds is not None
        if state_only(ds.meta.features) and not one_file_per_episode(ds):
            with self._commits.stage.patched():
                ds.meta.update_chunk_settings(data_files_size_in_mb=ONE_FILE_PER_EPISODE_MB)
            self._commits.publish()

    # -------------------------------------------------------------- per episode
    @property
    def num_episodes(self) -> int:
        """Episodes saved so far (committed or not), i.e. the index of the next one."""
        return self._commits.episodes + len(self._pending)

    @property
    def frames_in_episode(self) -> int:
        return self._frames

    def _open(self) -> LeRobotDataset:
        if self._finalized:
            raise DatasetError("this EpisodeWriter was finalized; resume to write more")
        if self._broken:
            raise DatasetError("an earlier save failed; this EpisodeWriter writes no more "
                               "(the dataset on disk holds the episodes committed before it)")
        if self._ds is None:
            self._ds = self._reopened()
        if self._held:
            held, self._held = self._held, []
            start = self._frames - len(held)
            for i, fr in enumerate(held):
                self._add(self._ds, fr, start + i)
        return self._ds

    def _reopened(self) -> LeRobotDataset:
        reopen = self._next if self._next is not None else Reopener(self.repo_id, self.root)
        self._next = None
        return reopen.result()

    def prepare_next(self) -> None:
        """Start reopening the dataset in the background (``LeRobotDataset.resume`` loads the
        episode metadata: ~0.3-1 s, more as the dataset grows). Frames added meanwhile are
        checked, held in memory and handed to lerobot once it is open. Without this call the
        first :meth:`add_frame` after a commit reopens it in the foreground."""
        if self._ds is None and self._next is None and not self._finalized:
            self._next = Reopener(self.repo_id, self.root)

    def add_frame(self, frame: Mapping[str, NDArray[Any]], task: str) -> None:
        """Append one frame (every feature key, float32; images HWC uint8) to the episode."""
        if self._drop:
            frame = {k: v for k, v in frame.items() if k not in self._drop}
        if self._legacy_state and len(frame.get(STATE_KEY, ())) > LEGACY_STATE_DIM:
            frame = {**frame, STATE_KEY: frame[STATE_KEY][:LEGACY_STATE_DIM]}
        if CONDITION_KEY in self._all_features and CONDITION_KEY not in frame:
            frame = {**frame, CONDITION_KEY: ""}  # type: ignore[dict-item]  # filled at save
        if self._ds is None and self._next is not None and self._next.running():
            self._hold({**frame, "task": task})
            return
        ds = self._open()
        self._add(ds, {**frame, "task": task}, self._frames)
        self._frames += 1

    def _hold(self, frame: dict[str, Any]) -> None:
        """Check a frame and keep it until the dataset is reopened."""
        from lerobot.datasets.feature_utils import validate_frame

        try:
            validate_frame(frame, self._all_features)
        except (ValueError, KeyError, TypeError) as err:
            raise DatasetError(f"frame {self._frames} does not fit the dataset: "
                               f"{err}") from None
        self._held.append(frame)
        self._frames += 1

    def _add(self, ds: LeRobotDataset, frame: dict[str, Any], index: int) -> None:
        try:
            ds.add_frame(frame)
        except (ValueError, KeyError, TypeError) as err:
            raise DatasetError(f"frame {index} does not fit the dataset: {err}") from None

    def save_episode(self, condition: Mapping[str, Any]) -> int:
        """Save the current episode with its condition; returns its episode index."""
        if self._frames == 0:
            raise DatasetError("cannot save an empty episode (no frames were added)")
        ds = self._open()
        index = self.num_episodes
        cond = json.loads(json.dumps(dict(condition), default=_json_default))
        self._fill_condition(ds, cond)
        files.test_hook(f"save episode {index}")
        with defer_sigint():
            try:
                with self._commits.stage.patched(), fast_state_save(self._fast):
                    ds.save_episode()
            except BaseException:
                self._fail()
                raise
            self._frames = 0
            self._pending[index] = cond
            if len(self._pending) >= self._checkpoint_every:
                self._checkpoint()
        return index

    def _fill_condition(self, ds: LeRobotDataset, cond: Mapping[str, Any]) -> None:
        """Every buffered frame's :data:`CONDITION_KEY`: the episode's condition as JSON."""
        if CONDITION_KEY not in self._all_features:
            return
        buf = getattr(getattr(ds, "writer", None), "episode_buffer", None)
        if not isinstance(buf, dict) or not isinstance(buf.get(CONDITION_KEY), list):
            raise DatasetError(f"cannot write the {CONDITION_KEY} column: lerobot "
                               "0.6.1's episode buffer is not there (pip install "
                               "'lerobot==0.6.1')")
        text = json.dumps(cond, sort_keys=True)
        buf[CONDITION_KEY] = [text] * len(buf[CONDITION_KEY])

    def discard_episode(self) -> int:
        """Drop the frames of the current episode; returns how many were dropped."""
        n = self._frames
        self._held = []
        if self._ds is not None and self._ds.has_pending_frames():
            self._ds.clear_episode_buffer()
        self._frames = 0
        return n

    def finalize(self) -> None:
        """Discard any unsaved frames, commit saved episodes and close lerobot's writers."""
        if self._finalized:
            return
        with defer_sigint():
            self.discard_episode()
            if self._next is not None:  # a prefetched writer holds no episode: close it
                with contextlib.suppress(DatasetError):
                    self._reopened().finalize()
            self._checkpoint(reopen=False)
        self._finalized = True

    # -------------------------------------------------------------- commit
    def _checkpoint(self, reopen: bool = True) -> None:
        if self._broken:
            return
        try:
            if self._ds is not None:
                with self._commits.stage.patched():
                    if reopen and self._close_only:
                        close_in_place(self._ds)
                    else:
                        self._ds.finalize()
                        self._ds = None
            if self._pending or self._commits.stage.staged:
                self._commits.add_conditions(self._pending)
                self._pending = {}
                self._commits.publish()
        except BaseException:
            self._fail()
            raise
        if reopen and self._prefetch_enabled and self._ds is None:
            self._next = Reopener(self.repo_id, self.root)

    def _fail(self) -> None:
        """A save failed half-way: drop what it staged (the committed dataset is untouched),
        or, once its publish has begun, leave it for :func:`settle` to complete."""
        self._broken = True
        self._pending = {}
        self._commits.stage.discard()

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finalize()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)
