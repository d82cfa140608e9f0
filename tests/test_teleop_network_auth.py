"""The teleop UDP stream takes only authenticated, fresh, unseen datagrams; every attack is
dropped and counted, and a listener without a key is refused in one line. Real UDP sockets on
loopback throughout: the attacker is another local socket, as in issue 18."""

import hashlib
import hmac
import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sherlearn.env  # noqa: F401
from sherlearn.cli import main
from sherlearn.env import ENV_ID
from sherlearn.errors import ConfigError
from sherlearn.teleop.bmat import BmatConfig
from sherlearn.teleop.devices import DeviceTeleop
from sherlearn.teleop.devices.auth import KEY_ENV, ReplayWindow, Verdict, load_key, parse_listen
from sherlearn.teleop.devices.network import NetworkDevice, StreamMessage, StreamSender

ROOT = Path(__file__).resolve().parents[1]
KEY = b"6f1c0e57a3b2d49088c1f2e3d4a5b6c7"
OTHER_KEY = b"00000000000000000000000000000000"
IDENTITY = (1.0, 0.0, 0.0, 0.0)


@pytest.fixture
def dev():
    # bounds wider than the defaults (0.2 s): a loaded test machine must not turn a replay
    # into a stale datagram; the stale test steps over this bound, not the default one
    d = NetworkDevice(host="127.0.0.1", port=0, key=KEY, timeout_s=1.0, window=8, max_age_s=1.0)
    d.open()
    yield d
    d.close()


@pytest.fixture
def attacker():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    yield s
    s.close()


def message(seq: int, x_m: float = 0.0, arm: str = "right", t_s: float | None = None):
    return StreamMessage(arm, seq, time.time() if t_s is None else t_s, (x_m, 0.0, 0.0),
                         IDENTITY, True, 1.0)


def settle(dev: NetworkDevice, datagrams: int):
    """Read until ``datagrams`` more have been judged (taken or dropped); the readings."""
    target = dev.accepted + dev.drops.total + datagrams
    deadline = time.monotonic() + 2.0
    while True:
        rd = dev.read(0.0)
        if dev.accepted + dev.drops.total >= target or time.monotonic() > deadline:
            assert dev.accepted + dev.drops.total == target, (dev.accepted, dev.drops)
            return rd
        time.sleep(0.002)


def x_of(reading) -> float:
    assert reading.sample is not None, reading.reason
    return float(reading.sample.position_m[0])


def test_a_datagram_built_from_the_docstring_is_taken(dev, attacker) -> None:
    payload = json.dumps({"v": 2, "arm": "left", "seq": 7, "t": time.time(), "p": [0.002, 0, 0],
                          "q": [1, 0, 0, 0], "engaged": True, "pedal": 0.8}).encode()
    attacker.sendto(payload + hmac.new(KEY, payload, hashlib.sha256).digest(), dev.address)
    rd = settle(dev, 1)
    assert x_of(rd["left"]) == 0.002 and rd["left"].sample.pedal == 0.8
    assert dev.drops.total == 0 and dev.accepted == 1


def test_forged_datagrams_are_dropped_and_counted(dev, attacker) -> None:
    good = message(5, 0.01)
    body = good.payload()
    tampered = bytearray(good.encode(KEY))
    tampered[body.index(b"0.01")] = ord("9")  # the pose changed after signing
    attacker.sendto(good.encode(OTHER_KEY), dev.address)  # signed with another key
    attacker.sendto(body + os.urandom(32), dev.address)  # a made-up tag
    attacker.sendto(body, dev.address)  # no tag at all (the old, unauthenticated format)
    attacker.sendto(bytes(tampered), dev.address)
    rd = settle(dev, 4)
    assert dev.drops.forged == 4 and dev.drops.total == 4 and dev.accepted == 0
    assert rd["right"].sample is None
    assert "4 forged (bad MAC)" in rd["right"].reason and "HMAC" in rd["right"].reason
    assert dev._window["right"].highest is None  # nothing forged moved the window
    attacker.sendto(message(5, 0.01).encode(KEY), dev.address)  # the genuine one is taken
    assert x_of(settle(dev, 1)["right"]) == 0.01


def test_a_forged_huge_seq_does_not_take_over_and_the_real_sender_keeps_control(
        dev, attacker) -> None:
    sender = StreamSender("127.0.0.1", dev.address[1], key=KEY, first_seq=1)
    try:
        for k in range(3):
            sender.send("right", [0.001 * k, 0, 0])
            assert x_of(settle(dev, 1)["right"]) == pytest.approx(0.001 * k)
        forged = message(10**15, 0.05)
        attacker.sendto(forged.payload() + os.urandom(32), dev.address)
        attacker.sendto(forged.encode(OTHER_KEY), dev.address)
        rd = settle(dev, 2)
        assert x_of(rd["right"]) == pytest.approx(0.002)  # still the real sender's pose
        for k in range(3, 6):
            sender.send("right", [0.001 * k, 0, 0])
            assert x_of(settle(dev, 1)["right"]) == pytest.approx(0.001 * k)
        assert dev.drops.forged == 2 and dev.drops.total == 2 and dev.accepted == 6
        assert dev._window["right"].highest == 6
    finally:
        sender.close()


def test_what_the_mac_stops_a_key_holder_could_do(dev, attacker) -> None:
    """The same seq=10^15 datagram with the right key does move the window: the real sender's
    next datagrams are below it. This is the takeover the MAC check prevents."""
    attacker.sendto(message(1, 0.001).encode(KEY), dev.address)
    attacker.sendto(message(10**15, 0.05).encode(KEY), dev.address)
    attacker.sendto(message(2, 0.002).encode(KEY), dev.address)
    rd = settle(dev, 3)
    assert x_of(rd["right"]) == 0.05 and dev.drops.too_old == 1


def test_replayed_datagrams_are_dropped_and_counted(dev) -> None:
    """A tap between sender and device forwards the stream and replays what it captured."""
    tap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tap.bind(("127.0.0.1", 0))
    tap.settimeout(1.0)
    sender = StreamSender("127.0.0.1", tap.getsockname()[1], key=KEY)
    try:
        captured = []
        for k in range(3):
            sender.send("right", [0.001 * (k + 1), 0, 0])
            captured.append(tap.recv(2048))
            tap.sendto(captured[-1], dev.address)
        assert x_of(settle(dev, 3)["right"]) == pytest.approx(0.003)
        for data in captured[:2] * 2:  # the first two, twice each
            tap.sendto(data, dev.address)
        rd = settle(dev, 4)
        assert dev.drops.replayed == 4 and dev.drops.total == 4 and dev.accepted == 3
        assert x_of(rd["right"]) == pytest.approx(0.003)  # not moved back
    finally:
        sender.close()
        tap.close()


def test_reordered_within_the_window_is_taken_once_beyond_it_dropped(dev, attacker) -> None:
    attacker.sendto(message(100, 0.003).encode(KEY), dev.address)
    attacker.sendto(message(92, 0.001).encode(KEY), dev.address)  # 8 behind: outside window 8
    attacker.sendto(message(95, 0.002).encode(KEY), dev.address)  # late, within the window
    attacker.sendto(message(95, 0.002).encode(KEY), dev.address)  # that one again
    rd = settle(dev, 4)
    assert dev.drops.too_old == 1 and dev.drops.replayed == 1 and dev.drops.total == 2
    assert dev.accepted == 2 and dev.late == 1
    assert x_of(rd["right"]) == 0.003  # the late one does not replace the newest
    assert "too old (behind the window)" in dev.drops.summary()


def test_stale_and_future_datagrams_are_dropped_counted_and_move_nothing(dev,
                                                                        attacker) -> None:
    now = time.time()
    attacker.sendto(message(10**6, 0.05, t_s=now - 1.5).encode(KEY), dev.address)  # stale
    attacker.sendto(message(10**6 + 1, 0.05, t_s=now + 1.0).encode(KEY), dev.address)  # future
    rd = settle(dev, 2)
    assert dev.drops.stale == 1 and dev.drops.future == 1 and dev.drops.total == 2
    assert rd["right"].sample is None and "1 stale" in rd["right"].reason
    assert "1 from the future" in rd["right"].reason and "sync" in rd["right"].reason
    attacker.sendto(message(3, 0.001).encode(KEY), dev.address)  # the window did not move
    assert x_of(settle(dev, 1)["right"]) == 0.001


def test_tags_are_compared_in_constant_time(dev, attacker, monkeypatch) -> None:
    import sherlearn.teleop.devices.auth as auth

    calls, compare = [], hmac.compare_digest

    def spy(a, b):
        calls.append((len(a), len(b)))
        return compare(a, b)

    monkeypatch.setattr(auth.hmac, "compare_digest", spy)
    attacker.sendto(message(1).encode(OTHER_KEY), dev.address)
    attacker.sendto(message(2).encode(KEY), dev.address)
    settle(dev, 2)
    assert calls == [(32, 32), (32, 32)] and dev.drops.forged == 1 and dev.accepted == 1


def test_window_against_a_plain_model_of_it() -> None:
    rng = np.random.default_rng(0)
    win, seen, top = ReplayWindow(16), set(), None
    for seq in rng.integers(0, 200, 3000):
        seq = int(seq)
        if top is not None and seq <= top - 16:
            want = Verdict.TOO_OLD
        elif seq in seen:
            want = Verdict.REPLAYED
        else:
            want = Verdict.NEW if top is None or seq > top else Verdict.LATE
            seen.add(seq)
            top = seq if top is None else max(top, seq)
        assert win.admit(seq) is want


def test_the_operator_sees_the_drops_in_the_status_and_in_the_log(dev, attacker,
                                                                 caplog) -> None:
    env = gym.make(ENV_ID, time_limit_s=1.0).unwrapped
    obs, _ = env.reset(seed=0)
    teleop = DeviceTeleop({"right": dev}, {"right": BmatConfig()})
    try:
        for _ in range(3):
            attacker.sendto(message(10**15).encode(OTHER_KEY), dev.address)
        time.sleep(0.05)
        with caplog.at_level(logging.WARNING, logger="sherlearn.teleop.devices.network"):
            teleop(obs)
        assert "3 forged (bad MAC)" in teleop.status["right"]
        lines = [r.getMessage() for r in caplog.records]
        assert len(lines) == 1 and "dropped 3 datagram(s)" in lines[0]
        assert "3 forged (bad MAC)" in lines[0]
    finally:
        env.close()


def test_the_headless_session_prints_the_drops(monkeypatch, capsys) -> None:
    monkeypatch.setenv(KEY_ENV, KEY.decode())
    port = free_udp_port()
    stop = threading.Event()

    def forge() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.is_set():
                try:
                    s.sendto(message(10**15).encode(OTHER_KEY), ("127.0.0.1", port))
                except OSError:
                    pass  # nothing listens yet
                time.sleep(0.01)

    th = threading.Thread(target=forge, daemon=True)
    th.start()
    try:
        assert main(["teleop", "--right", "network", "--left", "none", "--headless",
                     "--listen", f"127.0.0.1:{port}", "--duration", "1.2"]) == 0
    finally:
        stop.set()
        th.join()
    out = capsys.readouterr().out
    assert "right holds: network: no valid message" in out and "forged (bad MAC)" in out


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_cli(*argv: str, key: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != KEY_ENV}
    env["HF_HUB_OFFLINE"] = "1"
    if key is not None:
        env[KEY_ENV] = key
    return subprocess.run([sys.executable, "-m", "sherlearn", "teleop", *argv], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)


def test_listening_beyond_loopback_without_a_key_is_refused_in_one_line() -> None:
    res = run_cli("--right", "network", "--left", "none", "--headless",
                  "--listen", "0.0.0.0:5055", "--duration", "0.1")
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert "0.0.0.0:5055 is open to every computer" in res.stderr
    assert "--key-file" in res.stderr and KEY_ENV in res.stderr


@pytest.mark.parametrize("listen,says", [
    ("127.0.0.1:99999", "port must be in 1-65535, got 99999"),
    ("127.0.0.1:0", "port must be in 1-65535, got 0"),
    ("robot-pc:5055", "host must be an IPv4 address"),
    ("5055", "must be HOST:PORT"),
])
def test_a_bad_listen_is_one_line_and_exit_2(listen, says) -> None:
    res = run_cli("--right", "network", "--left", "none", "--headless", "--listen", listen,
                  key=KEY.decode())
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert says in res.stderr and "Traceback" not in res.stderr


def test_loopback_without_a_key_is_refused_too(monkeypatch, capsys) -> None:
    monkeypatch.delenv(KEY_ENV, raising=False)
    assert main(["teleop", "--right", "network", "--left", "none", "--headless"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs a shared key" in err and "every computer" not in err
    with pytest.raises(ConfigError, match="needs a shared key"):
        NetworkDevice(port=0)
    with pytest.raises(ConfigError, match="fewer than 16"):
        NetworkDevice(port=0, key=b"short")


def test_key_file_must_be_private(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(KEY_ENV, raising=False)
    path = tmp_path / "teleop.key"
    path.write_bytes(KEY + b"\n")
    path.chmod(0o644)
    with pytest.raises(ConfigError, match=r"open to group or others \(mode 0644\): run chmod 600"):
        load_key(path)
    path.chmod(0o640)
    with pytest.raises(ConfigError, match="mode 0640"):
        load_key(path)
    path.chmod(0o600)
    assert load_key(path) == KEY  # the trailing newline is not part of it
    with pytest.raises(ConfigError, match="cannot read the teleop key file"):
        load_key(tmp_path / "missing.key")
    monkeypatch.setenv(KEY_ENV, "  " + KEY.decode() + "\n")
    assert load_key() == KEY


def test_the_cli_takes_the_key_from_a_file(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.delenv(KEY_ENV, raising=False)
    path = tmp_path / "teleop.key"
    path.write_bytes(KEY)
    path.chmod(0o600)
    assert main(["teleop", "--right", "network", "--left", "none", "--headless", "--listen",
                 f"127.0.0.1:{free_udp_port()}", "--key-file", str(path),
                 "--duration", "0.2"]) == 0
    assert "right holds: network: no valid message" in capsys.readouterr().out
    path.chmod(0o604)
    assert main(["teleop", "--right", "network", "--left", "none", "--headless",
                 "--key-file", str(path)]) == 2
    assert "chmod 600" in capsys.readouterr().err


def test_parse_listen() -> None:
    assert parse_listen("127.0.0.1:5055") == ("127.0.0.1", 5055)
    assert parse_listen(":5055") == parse_listen("localhost:5055") == ("127.0.0.1", 5055)
    assert parse_listen("0.0.0.0:65535") == ("0.0.0.0", 65535)
