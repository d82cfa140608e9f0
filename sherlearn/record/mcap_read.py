"""Reading a session log back (:mod:`sherlearn.record.mcap_log` writes it): its ``/session``
record, then its attempts one at a time, each with its frames rebuilt as dataset rows
(:mod:`sherlearn.record.convert` turns them into a dataset).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import DatasetError
from sherlearn.features import (
    ACTION_FEATURE,
    FEATURE_BY_KEY,
    SAFETY_FEATURES,
    VISION_FEATURE,
    Feature,
    fill_copies,
)
from sherlearn.record.mcap_schemas import LOG_FORMAT, LOGGED_OBSERVATION
from sherlearn.record.spec import feature_mismatch, legacy_state

_MAGIC = b"\x89MCAP0\r\n"
_FRAME_TOPICS = ("/observation", "/action", "/safety")


@dataclass
class Attempt:
    """One attempt read back from a log; ``frames`` are dataset rows (float32, every tick)."""

    attempt: int
    task: str
    condition: dict[str, Any]
    status: str = "open"  # open | saved | discarded
    episode_index: int | None = None
    reason: str = ""
    frames: list[dict[str, NDArray[np.float32]]] = field(default_factory=list)


@dataclass
class SessionInfo:
    meta: dict[str, Any]
    truncated: bool = False


def _vec(feat: Feature, named: Mapping[str, Any]) -> NDArray[np.float32]:
    return np.array([np.nan if (v := named.get(n)) is None else v for n in feat.names],
                    dtype=np.float32)


def _frame(obs: Mapping[str, Any], act: Mapping[str, Any],
           saf: Mapping[str, Any]) -> dict[str, NDArray[np.float32]]:
    frame = {}
    for f in LOGGED_OBSERVATION:
        frame[f.key] = _vec(f, obs[f.key.removeprefix("observation.")])
    if (vision := obs.get("vision")) is not None:
        frame[VISION_FEATURE.key] = _vec(VISION_FEATURE, vision)
    fill_copies(frame)  # copy_of features; the state's sclera force (NaN in older logs)
    frame["action"] = _vec(ACTION_FEATURE, act)
    for f in SAFETY_FEATURES:
        frame[f.key] = _vec(f, saf[f.key.removeprefix("safety.")])
    return frame


def read_session(path: str | Path, salvage: bool = False
                 ) -> tuple[SessionInfo, Iterator[Attempt]]:
    """Read a session log: its ``/session`` record, then its attempts one at a time.

    Args:
        salvage: read a truncated log (a session that was killed) up to its last complete
            record, instead of refusing it.

    Raises:
        DatasetError: not an MCAP file, corrupt, truncated (without ``salvage``), or not a
            sherlearn session log.
    """
    path = Path(path)
    _check_ends(path, salvage)
    fh = open(path, "rb")  # noqa: SIM115 - closed by the generator
    try:
        source, meta = _open_messages(path, fh, salvage)
    except DatasetError:
        fh.close()
        raise
    info = SessionInfo(meta=meta)
    return info, _attempts(path, fh, source, info, salvage)


def _check_ends(path: Path, salvage: bool) -> None:
    """The MCAP magic at the start, and (unless ``salvage``) at the end."""
    if not path.is_file():
        raise DatasetError(f"no MCAP log at {path}")
    size = path.stat().st_size
    with open(path, "rb") as probe:
        head = probe.read(len(_MAGIC))
        probe.seek(max(0, size - len(_MAGIC)))
        tail = probe.read(len(_MAGIC))
    if head != _MAGIC:
        raise DatasetError(f"{path} is not a readable MCAP file (no MCAP magic at the start)")
    if tail != _MAGIC and not salvage:
        raise DatasetError(f"{path} is truncated (no MCAP footer: the session did not end "
                           "cleanly); pass --salvage to convert the episodes it holds")


def _open_messages(path: Path, fh: BinaryIO, salvage: bool
                   ) -> tuple[Iterator[Any], dict[str, Any]]:
    """The log's messages after its first, and that first one: the ``/session`` record."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader, SeekingReader

    try:
        if not salvage:
            reader = SeekingReader(fh, validate_crcs=True)  # a flipped byte is no message
            if reader.get_summary() is None:
                raise DatasetError(f"{path} is truncated (no summary/footer: the session did "
                                   "not end cleanly); pass --salvage to convert what it holds")
            source = reader.iter_messages(log_time_order=False)
        else:
            source = NonSeekingReader(fh).iter_messages(log_time_order=False)
        first = next(iter(source), None)
    except DatasetError:
        raise
    except (McapError, ValueError, OSError, EOFError, StopIteration, Exception) as err:  # noqa: BLE001
        raise DatasetError(f"{path} is not a readable MCAP file ({type(err).__name__}: "
                           f"{err})") from None
    if first is None or first[1].topic != "/session":
        raise DatasetError(f"{path} is not a sherlearn session log (no /session record first)")
    meta = json.loads(first[2].data)
    if meta.get("format") != LOG_FORMAT:
        raise DatasetError(f"{path}: unknown log format {meta.get('format')!r}, expected "
                           f"{LOG_FORMAT!r}")
    return source, meta


class _Assembler:
    """Attempts from the log's ``/episode``, ``/observation``, ``/action`` and ``/safety``
    messages, in log order; a frame is complete once its tick has all three."""

    def __init__(self) -> None:
        self.cur: Attempt | None = None
        self._parts: dict[int, dict[str, Any]] = {}

    def feed(self, topic: str, msg: dict[str, Any]) -> Attempt | None:
        """Take one message; returns the attempt it ends, if it ends one."""
        if topic == "/episode":
            return self._event(msg)
        cur = self.cur
        if cur is None or msg["attempt"] != cur.attempt:
            return None
        tick = msg["tick"]
        slot = self._parts.setdefault(tick, {})
        slot[topic] = msg
        if len(slot) == 3:
            del self._parts[tick]
            cur.frames.append(_frame(slot["/observation"], slot["/action"], slot["/safety"]))
        return None

    def _event(self, msg: dict[str, Any]) -> Attempt | None:
        if msg["event"] == "start":
            self.cur = Attempt(msg["attempt"], msg.get("task", ""), msg.get("condition", {}))
            self._parts = {}
            return None
        cur = self.cur
        if cur is None or msg["attempt"] != cur.attempt:
            return None
        cur.status = msg["event"]
        cur.episode_index = msg.get("episode_index")
        cur.reason = msg.get("reason", "")
        self.cur = None
        return cur


def _attempts(path: Path, fh: BinaryIO, source: Iterator[Any], info: SessionInfo,
              salvage: bool) -> Iterator[Attempt]:
    from mcap.exceptions import McapError

    asm = _Assembler()
    try:
        try:
            for _schema, channel, message in source:
                if channel.topic not in ("/episode", *_FRAME_TOPICS):
                    continue
                done = asm.feed(channel.topic, json.loads(message.data))
                if done is not None:
                    yield done
        except (McapError, EOFError, ValueError, KeyError, Exception) as err:  # noqa: BLE001 - zstd/struct errors in a damaged chunk
            if not salvage:
                raise DatasetError(f"{path} is corrupt ({type(err).__name__}: {err})") from None
            info.truncated = True
        if asm.cur is not None:  # the log ended inside an attempt
            asm.cur.status = "open"
            asm.cur.reason = "log ended (session killed)"
            yield asm.cur
    finally:
        fh.close()


def feature_names_match(meta: Mapping[str, Any]) -> list[str]:
    """Differences between the log's declared features and this build's (empty: same)."""
    feats = meta.get("features")
    if not isinstance(feats, Mapping):
        return ["the log declares no features"]
    want = {k: v.lerobot() for k, v in FEATURE_BY_KEY.items()}
    if VISION_FEATURE.key in feats:  # the environment's vision step was on
        want[VISION_FEATURE.key] = VISION_FEATURE.lerobot()
    # the log holds the float features; images and the per-episode condition string are not
    have = {k: v for k, v in feats.items() if v.get("dtype") not in ("video", "image", "string")}
    if legacy_state(have):  # from before the state held the force: _frame fills it in
        have = {**have, "observation.state": want["observation.state"]}
    return feature_mismatch(have, want)
