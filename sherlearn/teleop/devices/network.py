"""A device attached to another computer, streamed over UDP, each datagram authenticated.

Message format (version 2): a UTF-8 JSON object, then its 32-byte tag; at most 1024 bytes::

    datagram = payload + HMAC-SHA256(key, payload)
    payload  = {"v": 2, "arm": "right", "seq": 1765780000123456, "t": 1765780000.123456,
                "p": [x, y, z], "q": [qw, qx, qy, qz], "engaged": true, "pedal": 0.8}

``arm``: "right" or "left"; ``seq``: an integer in 0..2^63-1 that increases per arm, also across
restarts of the sender (:class:`StreamSender` starts at the time in microseconds since 1970);
``t``: the sender's wall clock when it sent [s since 1970, ``time.time()``]; ``p`` [m] and ``q``
(unit quaternion): the stylus pose in the device base {O}; ``engaged``: the clutch; ``pedal``:
0..1. Send at the device's rate (100-1000 Hz). The key is shared by both ends
(:mod:`sherlearn.teleop.devices.auth`: a file readable by its owner only, or
``$SHERLEARN_TELEOP_KEY``); there is no unauthenticated mode, on loopback neither.

The receiver checks, in this order, and drops and counts (``NetworkDevice.drops``) a datagram
that fails one: its size; its tag (constant-time; "forged"); the payload ("malformed"); ``t``
against this computer's clock: sent more than ``max_age_s`` ago ("stale") or more than
``max_future_s`` ahead ("future"); ``seq`` against the arm's anti-replay window of ``window``
numbers ("replayed", "too_old"). Only then does the window move, so a datagram without the key
changes nothing. A valid datagram older than the newest one taken (out of order, within the
window) is taken as seen but does not replace the newest. The operator sees the counts in the
reason an arm holds, and a warning is logged (``logging``, at most one line a second) while
datagrams are dropped.

``t`` is compared with the receiver's clock, so the two computers' clocks must agree to well
within ``max_future_s`` (NTP or chrony on a LAN: about a millisecond); if they do not, every
datagram is dropped as stale or future and the reason says by how much the clocks differ. If an
arm's newest datagram was sent more than ``timeout_s`` ago, that arm gets no sample and the
reason says how long the stream has been silent: the arm holds.

What it defends against: a sender without the key, on this computer or the network, driving an
arm with forged or altered datagrams (issue 18: one datagram with seq 10^15 from another local
socket took the right arm); a captured datagram replayed (the window) or delayed, or replayed
after the window forgot it (the age bound). What it does not: anyone who holds the key is a
sender (and can jump the sequence numbers); poses travel in the clear; a flood costs each read
at most ``MAX_PER_READ`` datagrams (about 2 us each when forged) and can crowd the real stream
out of the socket buffer, so that the arm holds: it fails safe.
"""

from __future__ import annotations

import json
import logging
import math
import os
import socket
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sherlearn.errors import ConfigError
from sherlearn.params import ARMS
from sherlearn.teleop.bmat import DeviceSample
from sherlearn.teleop.devices.auth import (
    TAG_BYTES,
    DropCounts,
    ReplayWindow,
    Verdict,
    check_key,
    is_loopback,
    listener_key,
    load_key,
    sign,
    verify,
)
from sherlearn.teleop.devices.base import DeviceError, DeviceReading

VERSION = 2
MAX_BYTES = 1024
MAX_SEQ = 2**63 - 1
MAX_PER_READ = 256  # datagrams taken per read: a flood costs each tick a bounded time

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StreamMessage:
    arm: str
    seq: int
    t_s: float
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    engaged: bool
    pedal: float

    def payload(self) -> bytes:
        return json.dumps({"v": VERSION, "arm": self.arm, "seq": self.seq, "t": self.t_s,
                           "p": list(self.position_m), "q": list(self.quat_wxyz),
                           "engaged": self.engaged, "pedal": self.pedal}).encode()

    def encode(self, key: bytes) -> bytes:
        """The datagram: payload and its tag under ``key``."""
        body = self.payload()
        return body + sign(key, body)

    @classmethod
    def decode(cls, data: bytes) -> StreamMessage:
        """Parse and validate one payload (its tag already checked); ValueError says why."""
        try:
            d = json.loads(data.decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"not a JSON message: {err}") from None
        if not isinstance(d, dict) or d.get("v") != VERSION:
            raise ValueError(f"expected a JSON object with \"v\": {VERSION}")
        if d.get("arm") not in ARMS:
            raise ValueError(f"\"arm\" must be one of {ARMS}, got {d.get('arm')!r}")
        seq = d.get("seq")
        if type(seq) is not int or not 0 <= seq <= MAX_SEQ:
            raise ValueError(f"\"seq\" must be an integer in 0..2^63-1, got {seq!r}")
        try:
            p = tuple(float(x) for x in d["p"])
            q = tuple(float(x) for x in d["q"])
            msg = cls(d["arm"], seq, float(d["t"]), p, q,  # type: ignore[arg-type]
                      bool(d["engaged"]), float(d["pedal"]))
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"bad field: {err!r}") from None
        vals = [*p, *q, msg.t_s, msg.pedal]
        if len(p) != 3 or len(q) != 4 or not all(math.isfinite(v) for v in vals):
            raise ValueError("\"p\" needs 3 and \"q\" 4 finite numbers")
        if abs(float(np.linalg.norm(q)) - 1.0) > 1e-3:
            raise ValueError("\"q\" must be a unit quaternion (w, x, y, z)")
        return msg

    def sample(self) -> DeviceSample:
        w, x, y, z = self.quat_wxyz
        rot = Rotation.from_quat([x, y, z, w]).as_matrix()
        return DeviceSample(self.t_s, np.array(self.position_m), rot, self.engaged,
                            float(np.clip(self.pedal, 0.0, 1.0)))


class NetworkDevice:
    """Receives the authenticated stream on ``host:port`` (UDP) for the arms it drives.

    Args:
        host, port: where to listen (IPv4; port 0: any free one, see ``address``).
        timeout_s: an arm whose newest datagram was sent longer ago holds [s].
        arms: the arms it drives.
        key: the shared key; ``None``: from ``key_file``, else ``$SHERLEARN_TELEOP_KEY``.
        window: the anti-replay window per arm [sequence numbers].
        max_age_s, max_future_s: a datagram sent longer ago, or stamped further ahead of
            ``clock``, is dropped [s].
        clock: this computer's wall clock [s since 1970].

    Raises:
        ConfigError: no key (on loopback neither) or a bad setting; the message says which.
    """

    name = "network"

    def __init__(self, host: str = "127.0.0.1", port: int = 5055, timeout_s: float = 0.2,
                 arms: Sequence[str] = ARMS, key: bytes | None = None,
                 key_file: str | os.PathLike[str] | None = None, window: int = 64,
                 max_age_s: float = 0.2, max_future_s: float = 0.05,
                 clock: Callable[[], float] = time.time) -> None:
        if not 0 <= port <= 65535:
            raise ConfigError(f"network device port must be in 0-65535, got {port}")
        for label, v in (("timeout_s", timeout_s), ("max_age_s", max_age_s),
                         ("max_future_s", max_future_s)):
            if not v > 0:
                raise ConfigError(f"network device {label} must be > 0, got {v}")
        try:
            is_loopback(host)
        except ValueError:
            raise ConfigError(f"network device host must be an IPv4 address, got {host!r}") \
                from None
        self.host, self.port = host, port
        self._key = check_key(key) if key is not None else listener_key(host, port, key_file)
        self.timeout_s = timeout_s
        self.max_age_s, self.max_future_s = max_age_s, max_future_s
        self.arms = tuple(arms)
        self.clock = clock
        self._window = {a: ReplayWindow(window) for a in ARMS}
        self._sock: socket.socket | None = None
        self._last: dict[str, StreamMessage] = {}
        self._drops = dict.fromkeys(DropCounts().__dataclass_fields__, 0)
        self._logged = DropCounts()
        self._logged_at = -math.inf
        self.accepted = 0
        self.late = 0  # valid, within the window, but older than the newest taken
        self.last_error = ""  # why the latest dropped datagram was dropped

    @property
    def address(self) -> tuple[str, int]:
        if self._sock is None:
            return self.host, self.port
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    @property
    def drops(self) -> DropCounts:
        """Datagrams dropped since the device was made, per reason."""
        return DropCounts(**self._drops)

    def open(self) -> None:
        if self._sock is not None:
            return  # already listening
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.host, self.port))
        except OSError as err:
            sock.close()
            raise DeviceError(f"cannot listen on udp://{self.host}:{self.port}: {err} "
                              f"(choose another --listen port)") from None
        sock.setblocking(False)
        self._sock = sock

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock = None

    def _drop(self, reason: str, detail: str) -> None:
        self._drops[reason] += 1
        self.last_error = f"{reason}: {detail}"

    def _take(self, data: bytes, now: float) -> None:
        """Check one datagram in the order of the module docstring; keep it or count why not."""
        if not TAG_BYTES < len(data) <= MAX_BYTES:
            return self._drop("malformed", f"{len(data)} bytes, not {TAG_BYTES + 1}-{MAX_BYTES}")
        body, tag = data[:-TAG_BYTES], data[-TAG_BYTES:]
        if not verify(self._key, body, tag):
            return self._drop("forged", "its HMAC does not match: another key, or not a "
                                        "sender of ours")
        try:
            msg = StreamMessage.decode(body)
        except ValueError as err:
            return self._drop("malformed", str(err))
        age = now - msg.t_s
        if age > self.max_age_s:
            return self._drop("stale", f"sent {age:.3f} s ago (max {self.max_age_s:.3f} s; if "
                                       f"every datagram is, sync the two computers' clocks)")
        if -age > self.max_future_s:
            return self._drop("future", f"stamped {-age:.3f} s ahead of this computer's clock "
                                        f"(max {self.max_future_s:.3f} s): sync the clocks")
        verdict = self._window[msg.arm].admit(msg.seq)
        if verdict is Verdict.REPLAYED:
            return self._drop("replayed", f"{msg.arm} seq {msg.seq} seen before")
        if verdict is Verdict.TOO_OLD:
            return self._drop("too_old", f"{msg.arm} seq {msg.seq} is below the window "
                                         f"(newest {self._window[msg.arm].highest})")
        self.accepted += 1
        if verdict is Verdict.LATE:
            self.late += 1  # out of order: the newer pose already taken stays
        else:
            self._last[msg.arm] = msg

    def _drain(self, now: float) -> None:
        assert self._sock is not None
        for _ in range(MAX_PER_READ):
            try:
                data = self._sock.recv(MAX_BYTES + 1)
            except BlockingIOError:
                break
            except OSError as err:
                self.last_error = str(err)
                break
            self._take(data, now)
        self._log_drops(now)

    def _log_drops(self, now: float) -> None:
        drops = self.drops
        if drops.total == self._logged.total or now - self._logged_at < 1.0:
            return
        log.warning("network: dropped %d datagram(s) on udp://%s:%d: %s (since start: %s); "
                    "last: %s", drops.total - self._logged.total, *self.address,
                    drops.minus(self._logged).summary(), drops.summary(), self.last_error)
        self._logged, self._logged_at = drops, now

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        """The newest authenticated sample per arm (``t_s`` unused: datagrams carry the
        sender's wall clock, compared with ``clock``)."""
        if self._sock is None:
            return {a: DeviceReading(None, "network stream not open") for a in self.arms}
        now = self.clock()
        self._drain(now)
        drops = self.drops
        bad = (f"; dropped {drops.summary()}; last: {self.last_error}" if drops.total else "")
        out = {}
        for arm in self.arms:
            msg = self._last.get(arm)
            if msg is None:
                out[arm] = DeviceReading(None, f"network: no valid message for the {arm} arm on "
                                               f"udp://{self.host}:{self.address[1]} yet{bad}")
                continue
            silent = now - msg.t_s
            if silent > self.timeout_s:
                out[arm] = DeviceReading(None, f"network: stream for the {arm} arm stopped "
                                               f"{silent:.2f} s ago (timeout "
                                               f"{self.timeout_s:.2f} s){bad}")
            else:
                out[arm] = DeviceReading(msg.sample(), "")
        return out


class StreamSender:
    """Sends a device's samples to a :class:`NetworkDevice` (run it on the device's computer).

    Args:
        host, port: the receiver's ``--listen`` address.
        key: the shared key; ``None``: from ``key_file``, else ``$SHERLEARN_TELEOP_KEY``.
        clock: the wall clock that stamps ``t`` [s since 1970].
        first_seq: the first sequence number of each arm; ``None``: the clock in
            microseconds, so that a restarted sender stays above the numbers it sent before.
    """

    def __init__(self, host: str, port: int, key: bytes | None = None,
                 key_file: str | os.PathLike[str] | None = None,
                 clock: Callable[[], float] = time.time, first_seq: int | None = None) -> None:
        self.addr = (host, port)
        self._key = check_key(key) if key is not None else load_key(key_file)
        self.clock = clock
        self._first = first_seq
        self._seq: dict[str, int] = {}
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def next_seq(self, arm: str) -> int:
        if arm not in ARMS:
            raise ConfigError(f"arm must be one of {ARMS}, got {arm!r}")
        prev = self._seq.get(arm)
        if prev is None:
            seq = int(self.clock() * 1e6) if self._first is None else self._first
        else:
            seq = prev + 1
        self._seq[arm] = seq
        return seq

    def send(self, arm: str, position_m: Sequence[float],
             quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0), engaged: bool = True,
             pedal: float = 1.0, t_s: float | None = None) -> StreamMessage:
        """Send one sample (``t_s``: when it was taken, default now) and return the message."""
        p = tuple(float(x) for x in position_m)
        q = tuple(float(x) for x in quat_wxyz)
        msg = StreamMessage(arm, self.next_seq(arm), self.clock() if t_s is None else t_s,
                            p, q, bool(engaged), float(pedal))  # type: ignore[arg-type]
        self._sock.sendto(msg.encode(self._key), self.addr)
        return msg

    def close(self) -> None:
        self._sock.close()
