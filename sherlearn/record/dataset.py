"""A sherlearn dataset, read: check it, load it with lerobot, read its conditions, recover it.

A sherlearn dataset is a plain LeRobot v3.0 dataset with ``meta/sherlearn.json`` beside it
(:mod:`sherlearn.record.sidecar`); it is written by :class:`~sherlearn.record.writer.EpisodeWriter`
(crash-safe: :mod:`sherlearn.record.staging`) and what is on disk is judged by
:mod:`sherlearn.record.integrity`. The writer's names are re-exported here, where callers have
always imported them from.

Heavy imports (lerobot, torch, datasets) happen inside the functions that need them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from sherlearn.errors import DatasetError
from sherlearn.record.integrity import DatasetState, settle
from sherlearn.record.lerobot_io import quiet_lerobot
from sherlearn.record.sidecar import (
    damage_message,
    dataset_state,
    read_info,
    read_sidecar,
)
from sherlearn.record.spec import (
    CONDITION_FEATURE,
    CONDITION_KEY,
    DEFAULT_REPO_ID,
    DEFAULT_ROBOT_TYPE,
    MICROSCOPE_KEY,
    ONE_FILE_PER_EPISODE_MB,
    SIDECAR,
    SIDECAR_FORMAT,
    dataset_features,
    feature_mismatch,
)
from sherlearn.record.writer import EpisodeWriter

if TYPE_CHECKING:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

__all__ = [
    "CONDITION_FEATURE", "CONDITION_KEY", "DEFAULT_REPO_ID", "DEFAULT_ROBOT_TYPE",
    "MICROSCOPE_KEY", "ONE_FILE_PER_EPISODE_MB", "SIDECAR", "SIDECAR_FORMAT", "EpisodeWriter",
    "check_dataset", "dataset_features", "feature_mismatch", "load_dataset",
    "read_conditions", "recover",
]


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
    side, state = dataset_state(root)
    if state.damage:
        raise DatasetError(f"{root}: {damage_message(root, state)}")
    return settle(root, side, state)


def read_conditions(root: str | Path) -> dict[int, dict[str, Any]]:
    """Each saved episode's condition, by episode index (``{}`` for a non-sherlearn dataset)."""
    root = Path(root)
    info = read_info(root)
    side = read_sidecar(root)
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
    side, state = dataset_state(root)
    if state.damage:
        raise DatasetError(f"{root} is damaged: {damage_message(root, state)}")
    info = read_info(root)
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
    quiet_lerobot()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        return LeRobotDataset(repo_id, root=root, **kwargs)
    except Exception as err:  # noqa: BLE001 - lerobot/datasets/pyarrow raise many types
        raise DatasetError(f"cannot load {root}: {type(err).__name__}: {err}") from None
