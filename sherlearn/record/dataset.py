"""A thin, crash-safe layer over lerobot's own ``LeRobotDataset`` (v3.0).

    add_frame* -> save_episode(condition) -> [finalize + commit]      (one saved episode)
    add_frame* -> discard_episode()                                   (re-record / interrupted)

The dataset on disk is always a plain LeRobot v3.0 dataset that
``LeRobotDataset(repo_id, root=DIR)`` loads unchanged. Two things are added beside it, in
``meta/sherlearn.json`` (written atomically, ``os.replace``):

- ``conditions``: each saved episode's condition (mode, posture, operator, seed, safety mode,
  ...), keyed by episode index; :func:`read_conditions` returns them.
- ``commit``: the state the last save made (its data, episode-metadata and video files with
  their sizes, and the bytes of ``info.json``, ``stats.json`` and ``tasks.parquet``), and
  ``previous``, the one before it.

Crash safety: every save is atomic (:mod:`sherlearn.record.staging`). lerobot's own writer
runs, but every file it writes under the dataset goes to ``<root>/.sherlearn-stage/``; then
the staged files are fsync'ed, the sidecar names the new state, and they are renamed in with
``os.replace``, ``info.json`` last (the commit point). A kill at any moment, inside lerobot's
save or inside the renames, leaves a dataset that plain ``LeRobotDataset`` loads with every
committed episode; before the commit point the new episode's files may be present, and are not
counted. :meth:`EpisodeWriter.resume` completes such a save; it refuses a damaged dataset
(a truncated or missing file, an info.json that is not the one saved) in one line that names
``sherlearn repair`` (:mod:`sherlearn.record.repair`), and writes nothing then.

How the episode files are closed, by default (``checkpoint_every=1``) after every saved episode:

- state-only datasets: one data file and one episode-metadata file per episode (the dataset's
  ``data_files_size_in_mb`` is set to :data:`ONE_FILE_PER_EPISODE_MB`, so lerobot's own
  file-rotation rule starts a new file at every episode); after the save, lerobot's two
  writers are closed (``DatasetWriter.close_writer``, ``LeRobotDatasetMetadata._close_writer``)
  and the same ``LeRobotDataset`` goes on with the next episode, in a new file. No reopen.
- datasets with images or video (or a lerobot without those two methods): the dataset is
  finalized and the next episode reopens it with ``LeRobotDataset.resume`` (~0.5 s of metadata
  loading, which ``prefetch`` moves to a background thread). lerobot appends a video episode
  to the last mp4 file; staged, that is a new copy renamed over the old one.

Ctrl-C is deferred while an episode is saved.

State-only saves. lerobot 0.6.1's ``save_episode`` spends most of its time in two per-row Python
loops that a dataset without images does not need: ``embed_images`` (a ``datasets.map`` that
returns its input unchanged when there is no image feature) and ``datasets.Dataset.from_dict``
encoding each numpy row of each column (``Features.encode_column``). With ``fast_save=True``
(default) and no image/video feature, for the duration of our ``save_episode`` the first is
skipped and the second gets its numeric columns as Arrow arrays, which ``datasets`` casts whole
(see :func:`_fast_state_save`); everything else is lerobot's own writer.
``tests/test_record_dataset.py`` checks that the parquet files written either way are identical.

Heavy imports (lerobot, torch, datasets) happen inside the functions that need them.
"""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import signal
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.features import OPTIONAL, lerobot_features
from sherlearn.record.staging import (
    INFO,
    SNAPSHOT_FILES,
    DatasetState,
    Stage,
    atomic_write_bytes,
    b64,
    commit_files,
    file_sizes,
    inspect,
    settle,
    test_hook,
)

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

SIDECAR = "meta/sherlearn.json"
SIDECAR_FORMAT = 1
DEFAULT_REPO_ID = "sherlearn/demos"
DEFAULT_ROBOT_TYPE = "sher_pair"
MICROSCOPE_KEY = "observation.images.microscope"
CONDITION_KEY = "sherlearn.condition"
"""A string feature that :meth:`EpisodeWriter.create` adds: each frame holds its episode's
condition as JSON (the same text on every frame, written at save time). lerobot's edit tools
(``lerobot-edit-dataset`` delete, split, merge) keep data columns with their episodes and drop
``meta/sherlearn.json``, so this is where ``sherlearn report`` finds conditions after an edit;
lerobot's policies ignore the column (not an ``observation.*`` or ``action`` key) and its stats
skip strings."""
CONDITION_FEATURE: dict[str, Any] = {"dtype": "string", "shape": (1,), "names": None}
_LEROBOT_DEFAULT_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
#: ``data_files_size_in_mb`` of state-only datasets: below any file's size, so lerobot's rotation
#: rule (``size + expected >= limit``) puts every episode in files of its own.
ONE_FILE_PER_EPISODE_MB = 1e-6

log = logging.getLogger(__name__)


# ---------------------------------------------------------------------------- features
def dataset_features(use_video: bool = False,
                     video_size: tuple[int, int] = (480, 480)) -> dict[str, dict[str, Any]]:
    """The ``features`` of a sherlearn dataset: the state features, plus the microscope video.

    Args:
        use_video: add ``observation.images.microscope`` (dtype ``video``).
        video_size: (height, width) of the microscope image [px].
    """
    feats = lerobot_features()
    if use_video:
        h, w = video_size
        feats[MICROSCOPE_KEY] = {"dtype": "video", "shape": (h, w, 3),
                                 "names": ["height", "width", "channels"]}
    return feats


def _norm_feature(ft: Mapping[str, Any]) -> tuple[str, tuple[int, ...], tuple[str, ...] | None]:
    names = ft.get("names")
    if isinstance(names, Mapping):  # lerobot allows {"motors": [...]}
        names = [n for v in names.values() for n in v]
    return (str(ft["dtype"]), tuple(int(s) for s in ft["shape"]),
            tuple(names) if names is not None else None)


def feature_mismatch(have: Mapping[str, Mapping[str, Any]],
                     want: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Human-readable differences between a dataset's features and the ones asked for."""
    have = {k: v for k, v in have.items() if k not in _LEROBOT_DEFAULT_KEYS}
    want = {k: v for k, v in want.items() if k not in _LEROBOT_DEFAULT_KEYS}
    out = []
    if missing := sorted(set(want) - set(have)):
        out.append(f"not in the dataset: {', '.join(missing)}")
    if extra := sorted(set(have) - set(want)):
        out.append(f"only in the dataset: {', '.join(extra)}")
    for key in sorted(set(have) & set(want)):
        (hd, hs, hn), (wd, ws, wn) = _norm_feature(have[key]), _norm_feature(want[key])
        if hd != wd:
            out.append(f"{key} dtype: dataset {hd}, asked {wd}")
        if hs != ws:
            out.append(f"{key} shape: dataset {hs}, asked {ws}")
        elif hn is not None and wn is not None and hn != wn:
            out.append(f"{key} names differ")
    return out


# ---------------------------------------------------------------------------- sidecar
def _sidecar_path(root: Path) -> Path:
    return root / SIDECAR


def _read_sidecar(root: Path) -> dict[str, Any] | None:
    path = _sidecar_path(root)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} is corrupt ({err}); it holds the episode conditions") from None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        raise DatasetError(f"{path}: unknown format {data.get('format')!r}, expected "
                           f"{SIDECAR_FORMAT}")
    return data


def _atomic_write(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def _info(root: Path) -> dict[str, Any]:
    path = root / "meta/info.json"
    if not path.exists():
        raise DatasetError(f"no LeRobot dataset at {root} (meta/info.json is missing)")
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DatasetError(f"{path} is corrupt: {err}") from None
    if not isinstance(info, dict) or "features" not in info or "fps" not in info:
        raise DatasetError(f"{path} is not a LeRobot info.json (no features/fps)")
    return info


def _repair_hint(root: Path) -> str:
    return f"`sherlearn repair --root {root}` restores the last good state"


def _damage_message(root: Path, state: DatasetState) -> str:
    more = f" (and {len(state.damage) - 1} more)" if len(state.damage) > 1 else ""
    return f"{state.damage[0]}{more}; {_repair_hint(root)}"


def _state(root: Path) -> tuple[dict[str, Any] | None, DatasetState]:
    """The sidecar and :func:`~sherlearn.record.staging.inspect` of ``root``; a folder that is
    no dataset at all raises as :func:`_info` does."""
    try:
        side = _read_sidecar(root)
    except DatasetError as err:
        raise DatasetError(f"{err}; {_repair_hint(root)}") from None
    if side is None or not side.get("commit"):
        _info(root)
    return side, inspect(root, side)


def recover(root: str | Path) -> list[str]:
    """Complete a save that a kill interrupted before its commit point (every save is atomic:
    its files are staged, then renamed in with info.json last), and remove staged leftovers.

    Returns:
        What was done, one line each (empty when nothing was).

    Raises:
        DatasetError: the dataset is damaged (a truncated or missing file, an info.json that
            is not the one saved); the message names ``sherlearn repair``.
    """
    root = Path(root)
    side, state = _state(root)
    if state.damage:
        raise DatasetError(f"{root}: {_damage_message(root, state)}")
    return settle(root, side, state)


def read_conditions(root: str | Path) -> dict[int, dict[str, Any]]:
    """Each saved episode's condition, by episode index (``{}`` for a non-sherlearn dataset)."""
    root = Path(root)
    info = _info(root)
    side = _read_sidecar(root)
    if side is None or not side.get("commit"):
        return {}
    # a save killed before its commit point: its condition is written, its episode not counted
    n = min(int(side["commit"]["total_episodes"]), int(info.get("total_episodes", 0)))
    return {int(k): v for k, v in side.get("conditions", {}).items() if int(k) < n}


def check_dataset(root: str | Path) -> dict[str, Any]:
    """Check that ``root`` holds a complete LeRobot dataset; return its ``info.json``.

    A save killed before its commit point is no damage: the dataset holds the episodes
    committed before it (plain lerobot loads them; :meth:`EpisodeWriter.resume` completes it).

    Raises:
        DatasetError: missing, corrupt, truncated, or files that disagree with info.json.
    """
    return _checked(Path(root))[2]


def _checked(root: Path) -> tuple[dict[str, Any] | None, DatasetState, dict[str, Any]]:
    if not root.exists():
        raise DatasetError(f"no dataset at {root}: the folder does not exist")
    side, state = _state(root)
    if state.damage:
        raise DatasetError(f"{root} is damaged: {_damage_message(root, state)}")
    info = _info(root)
    if int(info.get("total_episodes", 0)) == 0:
        raise DatasetError(f"{root} holds no episodes")
    return side, state, info


def load_dataset(root: str | Path, repo_id: str | None = None, **kwargs: Any) -> LeRobotDataset:
    """lerobot's ``LeRobotDataset`` for ``root``, after :func:`check_dataset`.

    Args:
        repo_id: label only (the data come from ``root``); default: the one recorded.
        kwargs: passed on to ``LeRobotDataset`` (``delta_timestamps``, ``episodes``, ...).
            After a save killed before its commit point, ``episodes`` defaults to the
            committed ones (the uncommitted episode's files are present and not counted).
    """
    root = Path(root)
    side, state, _ = _checked(root)
    if state.interrupted:
        kwargs.setdefault("episodes", list(range(state.episodes)))
    if repo_id is None:
        repo_id = (side or {}).get("repo_id", DEFAULT_REPO_ID)
    _quiet_lerobot()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        return LeRobotDataset(repo_id, root=root, **kwargs)
    except Exception as err:  # noqa: BLE001 - lerobot/datasets/pyarrow raise many types
        raise DatasetError(f"cannot load {root}: {type(err).__name__}: {err}") from None


def _quiet_lerobot() -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # lerobot logs a long traceback when torchcodec cannot load; pyav is used instead.
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    with contextlib.suppress(Exception):
        import datasets

        datasets.disable_progress_bars()


@contextlib.contextmanager
def _defer_sigint() -> Iterator[None]:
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


def _arrow_columns(mapping: Mapping[str, Any], features: Any) -> dict[str, Any]:
    """``mapping``'s numeric numpy columns as Arrow arrays of the ``features``' own types.

    ``datasets.Dataset.from_dict`` encodes a Python/numpy column row by row
    (``Features.encode_column``) but casts an Arrow array as a whole (``cast_array_to_feature``);
    for fixed-length float/int vectors both give the same table. Other columns pass unchanged.
    """
    import pyarrow as pa

    schema = features.arrow_schema
    out: dict[str, Any] = {}
    for name, data in mapping.items():
        typ = schema.field(name).type if name in schema.names else None
        col = data
        if isinstance(data, np.ndarray) and typ is not None:
            if (pa.types.is_fixed_size_list(typ) and data.ndim == 2
                    and data.shape[1] == typ.list_size and _numeric(typ.value_type)):
                flat = data.astype(typ.value_type.to_pandas_dtype()).reshape(-1)
                col = pa.FixedSizeListArray.from_arrays(pa.array(flat), type=typ)
            elif data.ndim == 1 and _numeric(typ):
                col = pa.array(data.astype(typ.to_pandas_dtype()))
        out[name] = col
    return out


def _numeric(typ: Any) -> bool:
    import pyarrow as pa

    return bool(pa.types.is_floating(typ) or pa.types.is_integer(typ))


class _DatasetsWithArrowColumns:
    """Stands for the ``datasets`` module inside lerobot's ``dataset_writer`` during one save:
    ``Dataset.from_dict`` gets its numeric columns as Arrow arrays; all else is ``datasets``."""

    def __init__(self, module: Any) -> None:
        self._module = module
        real = module.Dataset

        class Dataset(real):  # type: ignore[misc, valid-type]  # everything else: datasets'
            @staticmethod
            def from_dict(mapping: Mapping[str, Any], features: Any = None,
                          **kwargs: Any) -> Any:
                if features is not None:
                    mapping = _arrow_columns(mapping, features)
                return real.from_dict(mapping, features=features, **kwargs)

        self.Dataset = Dataset

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


@functools.cache
def _datasets_with_arrow_columns() -> _DatasetsWithArrowColumns:
    import datasets

    return _DatasetsWithArrowColumns(datasets)


@contextlib.contextmanager
def _fast_state_save(enabled: bool) -> Iterator[None]:
    """During one save of a dataset without images: skip lerobot's ``embed_images`` (a no-op
    then, but a per-row ``datasets.map``), and hand ``Dataset.from_dict`` Arrow columns.

    Guarded: only where ``lerobot.datasets.dataset_writer`` still calls a module-level
    ``embed_images`` and ``datasets.Dataset.from_dict``; otherwise lerobot's own path runs
    unchanged. ``tests/test_record_dataset.py`` checks that the files are the same either way.
    """
    if not enabled:
        yield
        return
    import datasets
    from lerobot.datasets import dataset_writer

    original = getattr(dataset_writer, "embed_images", None)
    if (original is None or getattr(original, "__name__", "") != "embed_images"
            or getattr(dataset_writer, "datasets", None) is not datasets):
        yield
        return
    dataset_writer.embed_images = lambda ds: ds
    dataset_writer.datasets = _datasets_with_arrow_columns()
    try:
        yield
    finally:
        dataset_writer.embed_images = original
        dataset_writer.datasets = datasets


def _state_only(features: Mapping[str, Mapping[str, Any]]) -> bool:
    return not any(ft["dtype"] in ("image", "video") for ft in features.values())


def _one_file_per_episode(ds: LeRobotDataset) -> bool:
    return float(ds.meta.info.data_files_size_in_mb) <= ONE_FILE_PER_EPISODE_MB


def _can_close_in_place(ds: LeRobotDataset) -> bool:
    """Whether the episode files of ``ds`` can be closed without finalizing it (see module doc):
    a state-only dataset with one file per episode, and a lerobot with the two close methods."""
    writer = getattr(ds, "writer", None)
    return (_state_only(ds.meta.features) and _one_file_per_episode(ds)
            and callable(getattr(writer, "close_writer", None))
            and callable(getattr(ds.meta, "_close_writer", None)))


def _close_in_place(ds: LeRobotDataset) -> None:
    """Write the footers of the episode's data and metadata files; ``ds`` stays open."""
    assert ds.writer is not None
    ds.writer.close_writer()
    ds.meta._close_writer()


# ---------------------------------------------------------------------------- writer
class EpisodeWriter:
    """Writes episodes into a LeRobot v3.0 dataset through ``LeRobotDataset``; crash-safe.

    Build with :meth:`create` (new dataset) or :meth:`resume` (append). Then per episode:
    :meth:`add_frame` for each frame and :meth:`save_episode` (or :meth:`discard_episode`);
    :meth:`finalize` at the end (also on errors: it never saves a half episode).

    Args (of create/resume):
        checkpoint_every: finalize and commit after every N saved episodes (1: every saved
            episode survives a SIGKILL; larger: faster, a kill loses up to N-1 saved episodes).
        fast_save: for datasets without images, skip lerobot's ``embed_images`` and build the
            episode table from Arrow columns (see module doc).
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
        self._side = side
        self._checkpoint_every = checkpoint_every
        self._pending: dict[int, dict[str, Any]] = {}  # saved, not yet committed
        self._frames = 0  # frames in the current (unsaved) episode
        self._finalized = False
        feats = ds.meta.features
        self._fast = fast_save and _state_only(feats)
        self._close_only = _can_close_in_place(ds)
        self.features = {k: v for k, v in feats.items() if k not in _LEROBOT_DEFAULT_KEYS}
        self.fps = int(ds.meta.fps)
        self.recovered: list[str] = []
        self._next: tuple[threading.Thread, dict[str, Any]] | None = None
        self._prefetch_enabled = prefetch
        self._held: list[dict[str, Any]] = []  # frames added while the dataset reopens
        self._all_features = dict(feats)
        self._drop = frozenset(OPTIONAL - set(feats))  # optional features this dataset lacks
        self._stage = Stage(root)
        self._broken = False  # a save failed half-way: lerobot's state is not the disk's

    # -------------------------------------------------------------- constructors
    @classmethod
    def create(cls, root: str | Path, repo_id: str = DEFAULT_REPO_ID, fps: int = 100,
               robot_type: str = DEFAULT_ROBOT_TYPE, use_video: bool = False, *,
               features: dict[str, dict[str, Any]] | None = None,
               video_size: tuple[int, int] = (480, 480), checkpoint_every: int = 1,
               fast_save: bool = True, prefetch: bool = False,
               condition_column: bool = True) -> EpisodeWriter:
        """A new, empty dataset at ``root`` (which must not exist, or be an empty folder).

        ``condition_column``: add :data:`CONDITION_KEY` (each episode's condition on its
        frames, as well as in the sidecar)."""
        root = Path(root)
        if root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise DatasetError(f"{root} already exists; pass --resume to append to it, or "
                               "choose another --root")
        if root.exists():
            root.rmdir()
        if fps < 1:
            raise DatasetError(f"fps must be a positive integer, got {fps}")
        _quiet_lerobot()
        _require_stage_hooks()
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        feats = features if features is not None else dataset_features(use_video, video_size)
        if condition_column:
            feats = {**feats, CONDITION_KEY: CONDITION_FEATURE}
        ds = LeRobotDataset.create(
            repo_id=repo_id, fps=fps, root=root, features=feats, robot_type=robot_type,
            use_videos=use_video,
            data_files_size_in_mb=ONE_FILE_PER_EPISODE_MB if _state_only(feats) else None)
        side: dict[str, Any] = {"format": SIDECAR_FORMAT, "repo_id": repo_id,
                                "conditions": {}, "commit": {}}
        writer = cls(root, repo_id, ds, side, checkpoint_every, fast_save, prefetch)
        writer._commit()
        return writer

    @classmethod
    def resume(cls, root: str | Path, repo_id: str = DEFAULT_REPO_ID, fps: int = 100,
               robot_type: str = DEFAULT_ROBOT_TYPE,
               features: dict[str, dict[str, Any]] | None = None, *,
               checkpoint_every: int = 1, fast_save: bool = True,
               prefetch: bool = False) -> EpisodeWriter:
        """Append to the dataset at ``root``, after checking fps, features and robot type.

        A damaged dataset (a truncated or missing file, an info.json that is not the one
        saved) is refused before anything is written, with a message naming
        ``sherlearn repair``. A save killed before its commit point is completed first
        (:func:`~sherlearn.record.staging.settle`; what was done is in :attr:`recovered`).
        """
        root = Path(root)
        if not root.exists():
            raise DatasetError(f"cannot resume: no dataset at {root}")
        side, state = _state(root)  # nothing is written before every check has passed
        if state.damage:
            raise DatasetError(f"cannot resume {root}: {_damage_message(root, state)}")
        info = _info(root)
        want = features if features is not None else dataset_features()
        # features added since the dataset was recorded, derived or report-only: its new
        # episodes go on without them (every other difference is refused)
        want = {k: v for k, v in want.items() if k in info["features"] or k not in OPTIONAL}
        problems = []
        if int(info["fps"]) != int(fps):
            problems.append(f"fps: dataset {info['fps']}, asked {fps}")
        if info.get("robot_type") != robot_type:
            problems.append(f"robot type: dataset {info.get('robot_type')!r}, asked "
                            f"{robot_type!r}")
        # the condition column is the writer's own, whichever way (datasets from before it
        # keep their conditions in the sidecar only)
        if diff := feature_mismatch(_without(info["features"], CONDITION_KEY),
                                    _without(want, CONDITION_KEY)):
            problems.append("features: " + "; ".join(diff))
        if problems:
            raise DatasetError(f"cannot resume {root}: " + "; ".join(problems))
        _quiet_lerobot()
        _require_stage_hooks()
        recovered = settle(root, side, state)
        side = _read_sidecar(root)
        if side is None or not side.get("commit"):  # a plain LeRobot dataset: adopt it
            side = {"format": SIDECAR_FORMAT, "repo_id": repo_id, "conditions": {},
                    "commit": {}}
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        try:
            ds = LeRobotDataset.resume(repo_id, root=root)
        except Exception as err:  # noqa: BLE001
            raise DatasetError(f"cannot resume {root}: {type(err).__name__}: {err}") from None
        writer = cls(root, repo_id, ds, side, checkpoint_every, fast_save, prefetch)
        writer.recovered = recovered
        if not side["commit"]:
            writer._commit()
        # e.g. a plain LeRobot dataset, with lerobot's default file size
        if _state_only(ds.meta.features) and not _one_file_per_episode(ds):
            # new episodes in files of their own (the old files are left as they are)
            with writer._stage.patched():
                ds.meta.update_chunk_settings(data_files_size_in_mb=ONE_FILE_PER_EPISODE_MB)
            writer._publish()
        return writer

    # -------------------------------------------------------------- per episode
    @property
    def num_episodes(self) -> int:
        """Episodes saved so far (committed or not), i.e. the index of the next one."""
        return int(self._side["commit"]["total_episodes"]) + len(self._pending)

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

    def _prefetch(self) -> None:
        """Reopen the dataset (``LeRobotDataset.resume``, ~0.3-1 s of metadata loading) in a
        background thread while the next episode starts; :meth:`_open` waits for it."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        box: dict[str, Any] = {}

        def work() -> None:
            try:
                box["ds"] = LeRobotDataset.resume(self.repo_id, root=self.root)
            except BaseException as err:  # noqa: BLE001 - re-raised in _reopened
                box["err"] = err

        thread = threading.Thread(target=work, name="sherlearn-reopen", daemon=True)
        thread.start()
        self._next = (thread, box)

    def _reopened(self) -> LeRobotDataset:
        if self._next is None:
            self._prefetch()
        assert self._next is not None
        thread, box = self._next
        self._next = None
        thread.join()
        if "err" in box:
            err = box["err"]
            raise DatasetError(f"cannot reopen {self.root}: {type(err).__name__}: {err}")
        return box["ds"]

    def prepare_next(self) -> None:
        """Start reopening the dataset in the background (``LeRobotDataset.resume`` loads the
        episode metadata: ~0.3-1 s, more as the dataset grows). Frames added meanwhile are
        checked, held in memory and handed to lerobot once it is open. Without this call the
        first :meth:`add_frame` after a commit reopens it in the foreground."""
        if self._ds is None and self._next is None and not self._finalized:
            self._prefetch()

    def add_frame(self, frame: Mapping[str, NDArray[Any]], task: str) -> None:
        """Append one frame (every feature key, float32; images HWC uint8) to the episode."""
        if self._drop:
            frame = {k: v for k, v in frame.items() if k not in self._drop}
        if CONDITION_KEY in self._all_features and CONDITION_KEY not in frame:
            frame = {**frame, CONDITION_KEY: ""}  # type: ignore[dict-item]  # filled at save
        if self._ds is None and self._next is not None and self._next[0].is_alive():
            from lerobot.datasets.feature_utils import validate_frame

            held = {**frame, "task": task}
            try:
                validate_frame(held, self._all_features)
            except (ValueError, KeyError, TypeError) as err:
                raise DatasetError(f"frame {self._frames} does not fit the dataset: "
                                   f"{err}") from None
            self._held.append(held)
            self._frames += 1
            return
        ds = self._open()
        self._add(ds, {**frame, "task": task}, self._frames)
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
        test_hook(f"save episode {index}")
        with _defer_sigint():
            try:
                with self._stage.patched(), _fast_state_save(self._fast):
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
        with _defer_sigint():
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
                with self._stage.patched():
                    if reopen and self._close_only:
                        _close_in_place(self._ds)
                    else:
                        self._ds.finalize()
                        self._ds = None
            if self._pending or self._stage.staged:
                self._side["conditions"].update({str(k): v for k, v in self._pending.items()})
                self._pending = {}
                self._publish()
        except BaseException:
            self._fail()
            raise
        if reopen and self._prefetch_enabled and self._ds is None:
            self._prefetch()

    def _fail(self) -> None:
        """A save failed half-way: drop what it staged (the committed dataset is untouched),
        or, once its publish has begun, leave it for :func:`settle` to complete."""
        self._broken = True
        self._pending = {}
        self._stage.discard()

    def _publish(self) -> None:
        """Commit what is staged (see :mod:`sherlearn.record.staging`): the sidecar names the
        new state and keeps the last one, then the files are renamed in, info.json last."""
        old = self._side["commit"]
        staged_info = self._stage.staged.get(INFO)
        info = json.loads(staged_info.read_bytes()) if staged_info else _info(self.root)
        new = {"total_episodes": int(info["total_episodes"]),
               "total_frames": int(info["total_frames"]),
               "files": {**commit_files(old), **self._stage.sizes()},
               "snapshot": self._stage.snapshot(old["snapshot"])}

        def write_sidecar() -> None:
            self._side["previous"] = old
            self._side["commit"] = new
            _atomic_write(_sidecar_path(self.root), json.dumps(self._side, indent=1))

        self._stage.publish(write_sidecar)

    def _commit(self) -> None:
        """Commit the dataset as it is on disk (a new or adopted dataset)."""
        info = _info(self.root)
        self._side.pop("previous", None)
        self._side["commit"] = {
            "total_episodes": int(info["total_episodes"]),
            "total_frames": int(info["total_frames"]),
            "files": file_sizes(self.root),
            "snapshot": {rel: b64((self.root / rel).read_bytes()) for rel in SNAPSHOT_FILES
                         if (self.root / rel).exists()},
        }
        _atomic_write(_sidecar_path(self.root), json.dumps(self._side, indent=1))

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finalize()


def _without(feats: Mapping[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in feats.items() if k != key}


def _require_stage_hooks() -> None:
    if missing := Stage.missing_hooks():
        import lerobot

        raise DatasetError(f"atomic saves need lerobot 0.6.1's writer; lerobot "
                           f"{getattr(lerobot, '__version__', '?')} lacks "
                           f"{', '.join(missing)}: pip install 'lerobot==0.6.1'")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)
