"""Signed commands: the robot side moves only for the registered sherlearn client.

ROS 1 has no access control: any node that reaches the master can publish on a robot's command
topic, and the callerid a message arrives with (``msg._connection_header['callerid']``) is a
claim the publisher makes, not a proof. So each command carries an HMAC-SHA256 under a key
that the client and the robot side share, over the topic, a sequence number, a time stamp and
the twist::

    client (RosPair.apply)                           robot side (stand-in, or gate.py's relay)
    twist (6,) in command axes ---sign(key)--------> verify(key): MAC, fresh, newer than the last
    geometry_msgs/TwistStamped on <linear_cmd>/signed     -> the robot's own limits -> servo
      header.stamp    = wall-clock send time (ns)
      header.frame_id = "sherlearn-hmac1 <seq> <64 hex digits>"
      twist           = linear [length unit/s], angular [angular unit/s], as ArmTopics says

``header.seq`` is not ours: rospy overwrites it with its per-publisher counter, so our own
sequence number travels in ``frame_id``. MAC input: a version tag, the signed topic (binds the
arm), seq (u64), stamp (i64 ns) and the six float64s of the twist, little-endian.

A command is accepted when (1) the MAC verifies (constant-time comparison), (2) its stamp is
within ``max_age_s`` (default 0.2 s) of the robot side's wall clock, either way, and (3) its
(stamp, seq) is strictly newer than the last accepted command on that topic.

What it defends against: a node without the key (on this host or the robots' network)
commanding the robot with unsigned, forged or altered messages; a captured command replayed
later (rule 3; rule 2 for a robot side that restarted), or onto the other arm (the MAC binds
the topic); a command held back and delivered more than ``max_age_s`` late.

What it does not: anyone who can read the key file (any process of the user it belongs to, and
root) is the client; commands and readings travel in the clear (no confidentiality); the
readings (joints, forces) are not signed, so a rogue node can feed the client false readings
(the robot side's own limits, on its own readings, are the line that holds then); denial of
service (flooding the topic, killing connections, a rogue master); on a real controller that
still listens on its plain topics, a rogue publishing there directly (see :mod:`gate`). The
clocks of the client and the robot side must agree within ``max_age_s`` (NTP across machines);
a clock step makes the robot side drop commands, i.e. stop: it fails safe.

The stand-in's episode resets (``std_msgs/String`` JSON on the reset topic) carry the same kind
of MAC and stamp in their JSON (:func:`sign_json`), so a rogue cannot reset the trial either.

The key: 32 random bytes as 64 hex digits in a file readable by its owner only
(``$SHERLEARN_ROS_KEY_FILE``, default ``~/.config/sherlearn/ros_command.key``), or the hex
digits in ``$SHERLEARN_ROS_KEY``; never on a command line, where ``ps`` shows it to everyone.
The robot side (stand-in, gate) creates the file when it is missing; copy it to the client's
machine for a client elsewhere.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sherlearn.errors import ConfigError

Array = NDArray[np.float64]

TAG = "sherlearn-hmac1"
SIGNED_TYPE = "geometry_msgs/TwistStamped"
KEY_ENV = "SHERLEARN_ROS_KEY"
KEY_FILE_ENV = "SHERLEARN_ROS_KEY_FILE"
DEFAULT_KEY_FILE = "~/.config/sherlearn/ros_command.key"
MIN_KEY_BYTES = 16
MAX_AGE_S = 0.2
"""Default freshness window: clock skew plus delivery; a later command is dropped."""
_PACK = struct.Struct("<Qq6d")


# ------------------------------------------------------------------ the key
def key_path(key_file: str | os.PathLike[str] | None = None) -> Path:
    """The key file: ``key_file``, else ``$SHERLEARN_ROS_KEY_FILE``, else the default."""
    text = str(key_file) if key_file else os.environ.get(KEY_FILE_ENV, "") or DEFAULT_KEY_FILE
    return Path(text).expanduser()


def load_key(key_file: str | os.PathLike[str] | None = None, create: bool = False) -> bytes:
    """The shared command key.

    ``$SHERLEARN_ROS_KEY`` (hex) wins unless ``key_file`` is given; else the file of
    :func:`key_path`, which ``create=True`` (the robot side) makes when missing (mode 600).

    Raises:
        ConfigError: no key, a key shorter than 16 bytes, not hex, or a file that others can
            read (one line that says the fix).
    """
    env_key = os.environ.get(KEY_ENV, "")
    if env_key and not key_file:
        return _parse_key(env_key, f"${KEY_ENV}")
    path = key_path(key_file)
    if not path.exists():
        if not create:
            raise ConfigError(
                f"no command key at {path}: start the robot side first (`sherlearn standin` "
                f"creates it), copy the robot side's key file here, or set ${KEY_FILE_ENV}")
        new_key_file(path)
    mode = path.stat().st_mode
    if mode & 0o077:
        raise ConfigError(f"the command key {path} can be read by others (mode "
                          f"{mode & 0o777:o}); run `chmod 600 {path}`")
    return _parse_key(path.read_text(), str(path))


def new_key_file(path: Path) -> Path:
    """Write 32 random bytes as hex to ``path``, readable by its owner only."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32) + "\n")
    return path


def _parse_key(text: str, where: str) -> bytes:
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        raise ConfigError(f"the command key in {where} is not hex digits") from None
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(f"the command key in {where} has {len(key)} bytes; it needs at least "
                          f"{MIN_KEY_BYTES} (delete it and let the robot side make a new one)")
    return key


# ------------------------------------------------------------------ signing
def mac(key: bytes, topic: str, seq: int, stamp_ns: int, twist: Array) -> str:
    """HMAC-SHA256 over (tag, topic, seq, stamp, twist) as 64 hex digits."""
    body = _PACK.pack(seq, stamp_ns, *(float(v) for v in twist))
    msg = TAG.encode() + b"\0" + topic.encode() + b"\0" + body
    return hmac.new(key, msg, hashlib.sha256).hexdigest()


class Signer:
    """The client's side: signs each command of one topic with a rising (stamp, seq).

    Args:
        key: the shared key.
        topic: the signed command topic it publishes on (part of the MAC).
        clock_ns: wall clock in ns (``time.time_ns``), shared with the robot side.
    """

    def __init__(self, key: bytes, topic: str, clock_ns: Any = time.time_ns) -> None:
        self._key, self.topic, self._clock_ns = key, topic, clock_ns
        self.seq = 0
        self._last_ns = 0

    def fields(self, twist: Array) -> tuple[int, int, str]:
        """(seq, stamp_ns, frame_id) for the next command carrying ``twist``."""
        self.seq += 1
        stamp = max(int(self._clock_ns()), self._last_ns + 1)  # strictly rising, clock steps too
        self._last_ns = stamp
        return self.seq, stamp, f"{TAG} {self.seq} {mac(self._key, self.topic, self.seq, stamp, twist)}"

    def sign(self, twist: Array, msg: Any) -> Any:
        """Fill a TwistStamped ``msg`` with ``twist`` (6,) [message units] and its signature."""
        tw = np.asarray(twist, dtype=float)
        _seq, stamp, frame = self.fields(tw)
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = map(float, tw[:3])
        msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = map(float, tw[3:])
        msg.header.stamp.secs, msg.header.stamp.nsecs = divmod(stamp, 1_000_000_000)
        msg.header.frame_id = frame
        return msg


# ------------------------------------------------------------------ verifying
class Verdict(NamedTuple):
    """One received command: the twist [message units] when accepted, else why not."""

    ok: bool
    twist: Array
    reason: str  # "" when accepted; else "unsigned", "bad_mac", "stale", "replay"
    seq: int
    age_s: float


@dataclass
class VerifierStats:
    accepted: int = 0
    unsigned: int = 0
    bad_mac: int = 0
    stale: int = 0
    replay: int = 0


class Verifier:
    """The robot side's check of one signed topic (see the module docstring for the rules).

    Args:
        key: the shared key.
        topic: the signed command topic it listens on.
        max_age_s: freshness window, either way, on the wall clock.
        clock_ns: wall clock in ns.
    """

    def __init__(self, key: bytes, topic: str, max_age_s: float = MAX_AGE_S,
                 clock_ns: Any = time.time_ns) -> None:
        if not max_age_s > 0:
            raise ConfigError("Verifier.max_age_s must be > 0")
        self._key, self.topic, self.max_age_s, self._clock_ns = key, topic, max_age_s, clock_ns
        self._last = (-1, -1)
        self.stats = VerifierStats()

    def check(self, msg: Any) -> Verdict:
        """Verify one TwistStamped; counts the outcome in :attr:`stats`."""
        lin, ang = msg.twist.linear, msg.twist.angular
        tw = np.array([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z], dtype=float)
        stamp = int(msg.header.stamp.secs) * 1_000_000_000 + int(msg.header.stamp.nsecs)
        age = (int(self._clock_ns()) - stamp) * 1e-9
        parts = str(msg.header.frame_id or "").split(" ")
        if (len(parts) != 3 or parts[0] != TAG or not parts[1].isascii()
                or not parts[1].isdigit()):
            return self._no("unsigned", tw, -1, age)
        seq = int(parts[1])
        if seq >= 2**64 or not parts[2].isascii() or not hmac.compare_digest(
                parts[2], mac(self._key, self.topic, seq, stamp, tw)):
            return self._no("bad_mac", tw, seq, age)
        if not abs(age) <= self.max_age_s:
            return self._no("stale", tw, seq, age)
        if (stamp, seq) <= self._last:
            return self._no("replay", tw, seq, age)
        self._last = (stamp, seq)
        self.stats.accepted += 1
        return Verdict(True, tw, "", seq, age)

    def _no(self, reason: str, tw: Array, seq: int, age: float) -> Verdict:
        setattr(self.stats, reason, getattr(self.stats, reason) + 1)
        return Verdict(False, np.zeros(6), reason, seq, age)


# ------------------------------------------------------------------ signed JSON (stand-in resets)
def sign_json(key: bytes, topic: str, fields: dict[str, Any], clock_ns: Any = time.time_ns) -> str:
    """``fields`` + a wall-clock stamp, as JSON carrying an HMAC over the topic and the rest."""
    doc = {**fields, "stamp_ns": int(clock_ns())}
    body = json.dumps(doc, sort_keys=True)
    return json.dumps({**doc, "mac": _mac_text(key, topic, body)})


def verify_json(key: bytes, topic: str, text: str, last_stamp_ns: int = -1,
                max_age_s: float = MAX_AGE_S, clock_ns: Any = time.time_ns) -> dict[str, Any] | None:
    """The fields of a :func:`sign_json` message, or None: unsigned, bad MAC, outside the
    freshness window, or not newer than ``last_stamp_ns``."""
    try:
        doc = json.loads(text)
        mac_hex = doc.pop("mac")
        stamp = int(doc["stamp_ns"])
    except (ValueError, KeyError, TypeError, AttributeError):
        return None
    if not isinstance(mac_hex, str) or not mac_hex.isascii() or not hmac.compare_digest(
            mac_hex, _mac_text(key, topic, json.dumps(doc, sort_keys=True))):
        return None
    if not abs(int(clock_ns()) - stamp) * 1e-9 <= max_age_s or stamp <= last_stamp_ns:
        return None
    return dict(doc)


def _mac_text(key: bytes, topic: str, body: str) -> str:
    msg = TAG.encode() + b"\0json\0" + topic.encode() + b"\0" + body.encode()
    return hmac.new(key, msg, hashlib.sha256).hexdigest()


def signed_topic(linear_cmd: str) -> str:
    """The signed command topic beside a robot's linear command topic."""
    return linear_cmd.rstrip("/") + "/signed"


def main(argv: list[str] | None = None) -> int:
    """``python -m sherlearn.robot.ros.auth new-key [PATH]``: make a key file (mode 600)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sherlearn.robot.ros.auth",
                                 description="make the shared command key of the ROS pair")
    ap.add_argument("action", choices=["new-key"])
    ap.add_argument("path", nargs="?", default=None,
                    help=f"key file (default ${KEY_FILE_ENV} or {DEFAULT_KEY_FILE})")
    args = ap.parse_args(argv)
    path = key_path(args.path)
    if path.exists():
        ap.exit(2, f"{ap.prog}: error: {path} exists; delete it first to replace the key\n")
    print(new_key_file(path))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
