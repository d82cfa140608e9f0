"""``meta/sherlearn.json``, the sidecar beside a LeRobot dataset, and the dataset's state.

The sidecar holds each saved episode's condition (``conditions``, by episode index) and the
state the last save made (``commit``: its data, episode-metadata and video files with their
sizes, and the bytes of ``info.json``, ``stats.json`` and ``tasks.parquet``), with ``previous``,
the one before it. It is always written atomically (``os.replace``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sherlearn.errors import DatasetError
from sherlearn.record.files import atomic_write_bytes
from sherlearn.record.integrity import DatasetState, inspect
from sherlearn.record.spec import SIDECAR, SIDECAR_FORMAT


def sidecar_path(root: Path) -> Path:
    return root / SIDECAR


def new_sidecar(repo_id: str) -> dict[str, Any]:
    """The sidecar of a dataset before its first commit."""
    return {"format": SIDECAR_FORMAT, "repo_id": repo_id, "conditions": {}, "commit": {}}


def read_sidecar(root: Path) -> dict[str, Any] | None:
    """The sidecar of ``root`` (None: a plain LeRobot dataset); DatasetError when corrupt."""
    path = sidecar_path(root)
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


def write_sidecar(root: Path, side: dict[str, Any]) -> None:
    atomic_write_bytes(sidecar_path(root), json.dumps(side, indent=1).encode())


def read_info(root: Path) -> dict[str, Any]:
    """``meta/info.json`` of the dataset at ``root``; DatasetError when it is none."""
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


def repair_hint(root: Path) -> str:
    return f"`sherlearn repair --root {root}` restores the last good state"


def damage_message(root: Path, state: DatasetState) -> str:
    more = f" (and {len(state.damage) - 1} more)" if len(state.damage) > 1 else ""
    return f"{state.damage[0]}{more}; {repair_hint(root)}"


def dataset_state(root: Path) -> tuple[dict[str, Any] | None, DatasetState]:
    """The sidecar and :func:`~sherlearn.record.integrity.inspect` of ``root``; a folder that
    is no dataset at all raises as :func:`read_info` does."""
    try:
        side = read_sidecar(root)
    except DatasetError as err:
        raise DatasetError(f"{err}; {repair_hint(root)}") from None
    if side is None or not side.get("commit"):
        read_info(root)
    return side, inspect(root, side)
