"""Commits: what the sidecar says is saved, and how a staged save becomes the new commit.

A save's files are staged (:class:`~sherlearn.record.staging.Stage`); :meth:`Commits.publish`
names the new state in ``meta/sherlearn.json`` (keeping the last one as ``previous``), then the
stage renames the files in, info.json last: the commit point.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sherlearn.record.files import INFO, commit_files, disk_commit
from sherlearn.record.sidecar import read_info, write_sidecar
from sherlearn.record.staging import Stage


class Commits:
    """The sidecar of the dataset at ``root`` and the stage of its next save."""

    def __init__(self, root: Path, side: dict[str, Any]) -> None:
        self.root = root
        self.side = side
        self.stage = Stage(root)

    @property
    def episodes(self) -> int:
        """Episodes committed."""
        return int(self.side["commit"]["total_episodes"])

    @property
    def any(self) -> bool:
        """Whether the dataset has a commit at all (a plain LeRobot dataset has none)."""
        return bool(self.side["commit"])

    def add_conditions(self, conditions: Mapping[int, Any]) -> None:
        """Saved episodes' conditions, written with the next commit."""
        self.side["conditions"].update({str(k): v for k, v in conditions.items()})

    def publish(self) -> None:
        """Commit what is staged (see :mod:`sherlearn.record.staging`): the sidecar names the
        new state and keeps the last one, then the files are renamed in, info.json last."""
        old = self.side["commit"]
        staged_info = self.stage.staged.get(INFO)
        info = json.loads(staged_info.read_bytes()) if staged_info else read_info(self.root)
        new = {"total_episodes": int(info["total_episodes"]),
               "total_frames": int(info["total_frames"]),
               "files": {**commit_files(old), **self.stage.sizes()},
               "snapshot": self.stage.snapshot(old["snapshot"])}

        def name_new_state() -> None:
            self.side["previous"] = old
            self.side["commit"] = new
            write_sidecar(self.root, self.side)

        self.stage.publish(name_new_state)

    def commit_as_is(self) -> None:
        """Commit the dataset as it is on disk (a new or adopted dataset)."""
        info = read_info(self.root)
        self.side.pop("previous", None)
        self.side["commit"] = disk_commit(self.root, int(info["total_episodes"]),
                                          int(info["total_frames"]))
        write_sidecar(self.root, self.side)
