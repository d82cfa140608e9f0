"""A device attached to another computer, streamed over UDP.

Message format (version 1): one UTF-8 JSON object per datagram (at most 1024 bytes)::

    {"v": 1, "arm": "right", "seq": 42, "t": 12.345,
     "p": [x, y, z], "q": [qw, qx, qy, qz], "engaged": true, "pedal": 0.8}

``arm``: "right" or "left"; ``seq``: increasing per arm (older or repeated ones are dropped);
``t``: the sender's clock [s] (only its differences are used: the velocity); ``p`` [m] and
``q`` (unit quaternion): the stylus pose in the device base {O}; ``engaged``: the clutch;
``pedal``: 0..1. Send at the device's rate (100-1000 Hz). :class:`StreamSender` writes them.

If an arm's latest valid message is older than ``timeout_s``, that arm gets no sample and the
reason says how long the stream has been silent: the arm holds. A message's age is the
receiver's clock minus its ``t`` mapped through the smallest (arrival - ``t``) seen so far
(clock offset plus the fastest delivery), so a datagram that sat in the socket buffer counts as
old: ``t`` must be the sender's monotonic clock in seconds.
"""

from __future__ import annotations

import json
import math
import socket
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from sherlearn.params import ARMS
from sherlearn.teleop.bmat import DeviceSample
from sherlearn.teleop.devices.base import DeviceError, DeviceReading

VERSION = 1
MAX_BYTES = 1024


@dataclass(frozen=True)
class StreamMessage:
    arm: str
    seq: int
    t_s: float
    position_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    engaged: bool
    pedal: float

    def encode(self) -> bytes:
        return json.dumps({"v": VERSION, "arm": self.arm, "seq": self.seq, "t": self.t_s,
                           "p": list(self.position_m), "q": list(self.quat_wxyz),
                           "engaged": self.engaged, "pedal": self.pedal}).encode()

    @classmethod
    def decode(cls, data: bytes) -> StreamMessage:
        """Parse and validate one datagram; ValueError says what is wrong."""
        try:
            d = json.loads(data.decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"not a JSON message: {err}") from None
        if not isinstance(d, dict) or d.get("v") != VERSION:
            raise ValueError(f"expected a JSON object with \"v\": {VERSION}")
        if d.get("arm") not in ARMS:
            raise ValueError(f"\"arm\" must be one of {ARMS}, got {d.get('arm')!r}")
        try:
            p = tuple(float(x) for x in d["p"])
            q = tuple(float(x) for x in d["q"])
            msg = cls(d["arm"], int(d["seq"]), float(d["t"]), p, q,  # type: ignore[arg-type]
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
    """Receives the stream on ``host:port`` (UDP) for the arms it drives."""

    name = "network"

    def __init__(self, host: str = "127.0.0.1", port: int = 5055, timeout_s: float = 0.2,
                 arms: Sequence[str] = ARMS) -> None:
        self.host, self.port = host, port
        self.timeout_s = timeout_s
        self.arms = tuple(arms)
        self._sock: socket.socket | None = None
        self._last: dict[str, StreamMessage] = {}
        self._offset: dict[str, float] = {}
        self._opened_at = 0.0
        self.rejected = 0
        self.last_error = ""

    @property
    def address(self) -> tuple[str, int]:
        if self._sock is None:
            return self.host, self.port
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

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
        self._opened_at = time.monotonic()

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock = None

    def _drain(self, now: float) -> None:
        assert self._sock is not None
        while True:
            try:
                data = self._sock.recv(MAX_BYTES + 1)
            except BlockingIOError:
                return
            except OSError as err:
                self.last_error = str(err)
                return
            try:
                if len(data) > MAX_BYTES:
                    raise ValueError(f"datagram over {MAX_BYTES} bytes")
                msg = StreamMessage.decode(data)
            except ValueError as err:
                self.rejected += 1
                self.last_error = str(err)
                continue
            prev = self._last.get(msg.arm)
            if prev is not None and msg.seq <= prev.seq:
                continue  # late or repeated datagram
            self._last[msg.arm] = msg
            self._offset[msg.arm] = min(self._offset.get(msg.arm, math.inf), now - msg.t_s)

    def read(self, t_s: float) -> Mapping[str, DeviceReading]:
        now = time.monotonic()
        if self._sock is None:
            return {a: DeviceReading(None, "network stream not open") for a in self.arms}
        self._drain(now)
        out = {}
        for arm in self.arms:
            msg = self._last.get(arm)
            bad = f"; last rejected message: {self.last_error}" if self.rejected else ""
            if msg is None:
                out[arm] = DeviceReading(None, f"network: no message for the {arm} arm on "
                                               f"udp://{self.host}:{self.address[1]} yet{bad}")
                continue
            silent = now - (msg.t_s + self._offset[arm])
            if silent > self.timeout_s:
                out[arm] = DeviceReading(None, f"network: stream for the {arm} arm stopped "
                                               f"{silent:.2f} s ago (timeout "
                                               f"{self.timeout_s:.2f} s){bad}")
            else:
                out[arm] = DeviceReading(msg.sample(), "")
        return out


class StreamSender:
    """Sends a device's samples to a :class:`NetworkDevice` (run it on the device's computer)."""

    def __init__(self, host: str, port: int) -> None:
        self.addr = (host, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._seq = {a: 0 for a in ARMS}

    def send(self, arm: str, t_s: float, position_m: Sequence[float],
             quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0), engaged: bool = True,
             pedal: float = 1.0) -> None:
        self._seq[arm] += 1
        p = tuple(float(x) for x in position_m)
        q = tuple(float(x) for x in quat_wxyz)
        msg = StreamMessage(arm, self._seq[arm], float(t_s), p, q,  # type: ignore[arg-type]
                            bool(engaged), float(pedal))
        self._sock.sendto(msg.encode(), self.addr)

    def close(self) -> None:
        self._sock.close()
