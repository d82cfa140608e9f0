"""Authentication of the teleop command stream: the shared key, the MAC, the anti-replay window.

Each datagram ends in ``HMAC-SHA256(key, payload)`` (32 bytes), checked in constant time before
anything in it is read. The key is shared by the sender and the receiver and comes from a file
(``--key-file``, readable by its owner only, as ssh requires of a private key) or from the
environment variable ``SHERLEARN_TELEOP_KEY``; never from the command line, where every user of
the machine can read it (``ps``). Make one with::

    (umask 077; python -c "import secrets; print(secrets.token_hex(32))" > ~/.sherlearn-teleop.key)

The bytes of the file or variable, less surrounding whitespace, are the key (at least 16).

The sequence numbers of an arm pass a sliding window as in IPsec (RFC 4303, section 3.4.3) and
DTLS (RFC 6347, section 4.1.2.6): a number above the highest seen moves the window up; one within
``size`` below it is accepted once (``late``: it arrived out of order); one already seen is a
replay and one below the window is too old. The window moves only for a datagram whose MAC and
timestamp have passed, so a forged sequence number of 10^15 moves nothing.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, fields
from enum import Enum

from sherlearn.errors import ConfigError

KEY_ENV = "SHERLEARN_TELEOP_KEY"
MIN_KEY_BYTES = 16
TAG_BYTES = hashlib.sha256().digest_size  # 32
MAKE_KEY = ('make one with: (umask 077; python -c "import secrets; '
            'print(secrets.token_hex(32))" > KEYFILE)')


def load_key(key_file: str | os.PathLike[str] | None = None,
             environ: Mapping[str, str] = os.environ) -> bytes:
    """The shared key from ``key_file``, else from ``$SHERLEARN_TELEOP_KEY``.

    Raises:
        ConfigError: no key; the file is missing, not a regular file, not the user's own, or
            open to group or others; the key is shorter than 16 bytes.
    """
    if key_file is not None:
        return _key_from_file(os.fspath(key_file))
    text = environ.get(KEY_ENV, "")
    if not text.strip():
        raise ConfigError(f"the teleop stream needs a shared key: pass --key-file KEYFILE or set "
                          f"{KEY_ENV} on both computers; {MAKE_KEY}")
    return check_key(text.encode(), f"${KEY_ENV}")


def listener_key(host: str, port: int, key_file: str | os.PathLike[str] | None = None,
                 environ: Mapping[str, str] = os.environ) -> bytes:
    """:func:`load_key` for a receiver on ``host:port``; its error says when that address is
    reachable beyond this computer."""
    try:
        return load_key(key_file, environ)
    except ConfigError as err:
        if is_loopback(host):
            raise
        raise ConfigError(f"udp://{host}:{port} is open to every computer that reaches it; "
                          f"{err}") from None


def _key_from_file(path: str) -> bytes:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as err:
        raise ConfigError(f"cannot read the teleop key file {path}: {err.strerror}; "
                          f"{MAKE_KEY.replace('KEYFILE', path)}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())  # of the file opened, not of a name that may have changed
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"the teleop key file {path} is not a regular file")
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            raise ConfigError(f"the teleop key file {path} belongs to another user (uid "
                              f"{st.st_uid}): use a key file of your own")
        if st.st_mode & 0o077:
            raise ConfigError(f"the teleop key file {path} is open to group or others (mode "
                              f"{stat.S_IMODE(st.st_mode):04o}): run chmod 600 {path}")
        data = f.read(4097)
    if len(data) > 4096:
        raise ConfigError(f"the teleop key file {path} holds over 4096 bytes: is it the key?")
    return check_key(data, path)


def check_key(raw: bytes, where: str = "the key given") -> bytes:
    """``raw`` less surrounding whitespace; ConfigError if shorter than 16 bytes."""
    key = raw.strip()
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(f"the teleop key in {where} has {len(key)} bytes, fewer than "
                          f"{MIN_KEY_BYTES}; {MAKE_KEY}")
    return key


def sign(key: bytes, payload: bytes) -> bytes:
    """The 32-byte tag of ``payload``: HMAC-SHA256 under ``key``."""
    return hmac.new(key, payload, hashlib.sha256).digest()


def verify(key: bytes, payload: bytes, tag: bytes) -> bool:
    """Whether ``tag`` is ``payload``'s, compared in constant time."""
    return hmac.compare_digest(sign(key, payload), tag)


def parse_listen(text: str, flag: str = "--listen") -> tuple[str, int]:
    """``HOST:PORT`` -> (IPv4 host, port in 1-65535); an empty HOST or ``localhost`` is
    127.0.0.1. Raises ConfigError naming ``flag`` and what is wrong."""
    host, colon, port = text.strip().rpartition(":")
    if not colon or not port.isdigit():
        raise ConfigError(f"{flag} must be HOST:PORT, e.g. 127.0.0.1:5055, got {text!r}")
    if not 1 <= int(port) <= 65535:
        raise ConfigError(f"{flag} port must be in 1-65535, got {port} (in {text!r})")
    host = "127.0.0.1" if host in ("", "localhost") else host
    try:
        ipaddress.IPv4Address(host)
    except ValueError:
        raise ConfigError(f"{flag} host must be an IPv4 address (127.0.0.1 for this computer, "
                          f"0.0.0.0 for every interface), got {host!r}") from None
    return host, int(port)


def is_loopback(host: str) -> bool:
    """Whether an IPv4 address is on this computer only (127.0.0.0/8)."""
    return ipaddress.IPv4Address(host).is_loopback


class Verdict(Enum):
    NEW = "new"            # above the highest seen: accepted, the window moves up
    LATE = "late"          # unseen, within the window: accepted, out of order
    REPLAYED = "replayed"  # seen before
    TOO_OLD = "too_old"    # below the window


class ReplayWindow:
    """The anti-replay window of one stream (one arm): the highest sequence number accepted and
    a bitmap of the ``size`` numbers below and including it (bit i: ``highest - i`` seen)."""

    def __init__(self, size: int = 64) -> None:
        if size < 1:
            raise ConfigError(f"the anti-replay window size must be >= 1, got {size}")
        self.size = size
        self.highest: int | None = None
        self._seen = 0

    def admit(self, seq: int) -> Verdict:
        """Accept ``seq`` (marking it seen) or say why not; only NEW moves the window."""
        if self.highest is None or seq > self.highest:
            shift = self.size if self.highest is None else seq - self.highest
            self._seen = ((self._seen << shift) | 1) & ((1 << self.size) - 1) \
                if shift < self.size else 1
            self.highest = seq
            return Verdict.NEW
        back = self.highest - seq
        if back >= self.size:
            return Verdict.TOO_OLD
        if self._seen >> back & 1:
            return Verdict.REPLAYED
        self._seen |= 1 << back
        return Verdict.LATE


@dataclass(frozen=True)
class DropCounts:
    """Datagrams dropped, per reason, since the device opened."""

    forged: int = 0     # bad MAC (or none): another key, or not a sender of ours
    malformed: int = 0  # bad size, or a MAC that checks over a payload that does not parse
    replayed: int = 0   # a sequence number seen before
    too_old: int = 0    # a sequence number below the anti-replay window
    stale: int = 0      # sent longer ago than the age bound
    future: int = 0     # stamped ahead of this computer's clock beyond the bound

    @property
    def total(self) -> int:
        return sum(getattr(self, f.name) for f in fields(self))

    def summary(self) -> str:
        """E.g. ``"3 forged (bad MAC), 1 replayed"``; empty when nothing was dropped."""
        names = {"forged": "forged (bad MAC)", "too_old": "too old (behind the window)",
                 "future": "from the future"}
        return ", ".join(f"{getattr(self, f.name)} {names.get(f.name, f.name)}"
                         for f in fields(self) if getattr(self, f.name))

    def minus(self, other: DropCounts) -> DropCounts:
        return DropCounts(*(getattr(self, f.name) - getattr(other, f.name) for f in fields(self)))
