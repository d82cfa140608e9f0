"""MCAP session log -> LeRobot dataset with the same (state) features: ``sherlearn convert``.

    read_session(log) -> attempts -> saved ones, in order -> every ``stride``-th tick
      -> EpisodeWriter (create or resume) -> dataset + conditions

Only attempts the session saved are converted (re-recorded or interrupted ones are skipped,
unless ``include_unsaved``); each keeps its task and condition, and ``observation.vision``
where the session had it. The dataset is state-only: the log's microscope images (JPEG on
``/microscope/image``, with ``record --video``) are for viewing, not converted.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sherlearn.errors import ConfigError, DatasetError
from sherlearn.features import VISION_FEATURE
from sherlearn.record.mcap_read import Attempt, feature_names_match, read_session
from sherlearn.record.spec import DEFAULT_REPO_ID, DEFAULT_ROBOT_TYPE, dataset_features
from sherlearn.record.writer import EpisodeWriter


@dataclass
class ConvertResult:
    episodes: list[int] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    truncated: bool = False
    fps: int = 0


def convert_log(log: str | Path, root: str | Path, repo_id: str | None = None,
                fps: int | None = None, resume: bool = False, salvage: bool = False,
                include_unsaved: bool = False) -> ConvertResult:
    """Write the saved episodes of the session log ``log`` into the dataset at ``root``.

    Args:
        fps: dataset fps (default: the session's dataset fps); must divide the control rate.
        resume: append to an existing dataset (fps, features, robot type must match).
        salvage: accept a truncated log (a killed session): convert its complete attempts.
        include_unsaved: also convert attempts that were discarded or cut off.
    """
    info, attempts = read_session(log, salvage=salvage)
    meta = info.meta
    if diff := feature_names_match(meta):
        raise DatasetError(f"{log}: its features differ from this sherlearn's: "
                           + "; ".join(diff))
    fps, stride = _fps_and_stride(meta, fps)
    result = ConvertResult(fps=fps)
    writer: EpisodeWriter | None = None
    try:
        for att in attempts:
            if (why := _skip(att, include_unsaved)) is not None:
                result.skipped.append(why)
                continue
            if writer is None:
                writer = _open_writer(root, repo_id or meta.get("repo_id", DEFAULT_REPO_ID), fps,
                                      meta.get("robot_type", DEFAULT_ROBOT_TYPE), resume,
                                      VISION_FEATURE.key in meta["features"])
            result.episodes.append(_write_attempt(writer, att, stride, fps, Path(log).name))
    finally:
        if writer is not None:
            writer.finalize()
    result.truncated = info.truncated
    if not result.episodes:
        raise DatasetError(f"{log} holds no saved episode to convert"
                           + (f" (skipped: {', '.join(result.skipped)})" if result.skipped
                              else ""))
    return result


def _fps_and_stride(meta: Mapping[str, Any], fps: int | None) -> tuple[int, int]:
    """The dataset's fps (default: the session's) and the ticks per frame; ConfigError when
    it does not divide the log's control rate."""
    rate = float(meta["control_rate_hz"])
    fps = int(fps if fps is not None else meta.get("dataset_fps", round(rate)))
    ratio = rate / fps if fps > 0 else 0.0
    stride = round(ratio)
    if fps < 1 or stride < 1 or abs(ratio - stride) > 1e-6:
        n = round(rate)
        valid = ", ".join(str(d) for d in range(n, 0, -1) if n % d == 0)
        raise ConfigError(f"--fps {fps} does not divide the log's {rate:g} Hz rate; choose one "
                          f"of: {valid}")
    return fps, stride


def _skip(att: Attempt, include_unsaved: bool) -> str | None:
    """Why the attempt is not converted (None: it is)."""
    if att.status != "saved" and not include_unsaved:
        return (f"attempt {att.attempt} ({att.status}"
                f"{': ' + att.reason if att.reason else ''})")
    if not att.frames:
        return f"attempt {att.attempt} (no frames)"
    return None


def _open_writer(root: str | Path, repo_id: str, fps: int, robot_type: str,
                 resume: bool, vision: bool) -> EpisodeWriter:
    feats = dataset_features(vision=vision)
    return (EpisodeWriter.resume(root, repo_id, fps, robot_type, feats)
            if resume else EpisodeWriter.create(root, repo_id, fps, robot_type, features=feats))


def _write_attempt(writer: EpisodeWriter, att: Attempt, stride: int, fps: int,
                   log_name: str) -> int:
    """Every ``stride``-th tick of the attempt as one episode; returns its index."""
    for frame in att.frames[::stride]:
        writer.add_frame(frame, att.task)
    cond = {**att.condition, "fps": fps, "source": "sherlearn convert",
            "log": {"file": log_name, "attempt": att.attempt,
                    "status": att.status, "episode_index": att.episode_index}}
    return writer.save_episode(cond)
