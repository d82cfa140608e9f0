"""Signed commands (sherlearn.robot.ros.auth): what the robot side accepts, and the key's handling.
No ROS needed: the verifier reads messages by attribute, so plain namespaces stand in."""

from __future__ import annotations

import os
import stat
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

from sherlearn.errors import ConfigError
from sherlearn.robot.ros import auth

KEY = bytes(range(32))
TOPIC = "/eyerobot2/desiredTipVelocities/signed"


def twist_stamped() -> NS:
    v3 = lambda: NS(x=0.0, y=0.0, z=0.0)  # noqa: E731
    return NS(header=NS(seq=0, stamp=NS(secs=0, nsecs=0), frame_id=""),
              twist=NS(linear=v3(), angular=v3()))


class Clock:
    def __init__(self, t_ns: int = 1_700_000_000 * 10**9) -> None:
        self.t = t_ns

    def __call__(self) -> int:
        return self.t


def signed(signer: auth.Signer, tw: list[float]) -> NS:
    return signer.sign(np.array(tw), twist_stamped())


def test_a_signed_command_is_accepted_once_and_carries_its_twist() -> None:
    clock = Clock()
    signer, ver = auth.Signer(KEY, TOPIC, clock), auth.Verifier(KEY, TOPIC, clock_ns=clock)
    msg = signed(signer, [12.0, 0, 0, 0, 0.1, 0])
    got = ver.check(msg)
    assert got.ok and got.seq == 1 and got.twist.tolist() == [12.0, 0, 0, 0, 0.1, 0]
    assert ver.check(msg).reason == "replay"  # the same message again
    clock.t += 10**7
    assert ver.check(signed(signer, [1.0, 0, 0, 0, 0, 0])).ok
    assert (ver.stats.accepted, ver.stats.replay) == (2, 1)


def test_unsigned_forged_and_altered_commands_are_dropped() -> None:
    clock = Clock()
    ver = auth.Verifier(KEY, TOPIC, clock_ns=clock)
    plain = twist_stamped()
    plain.twist.linear.x = 12.0
    assert ver.check(plain).reason == "unsigned"
    assert ver.check(signed(auth.Signer(os.urandom(32), TOPIC, clock), [12.0, 0, 0, 0, 0, 0])
                     ).reason == "bad_mac"  # a rogue's own key
    msg = signed(auth.Signer(KEY, TOPIC, clock), [1.0, 0, 0, 0, 0, 0])
    msg.twist.linear.x = 12.0  # altered on the way
    assert ver.check(msg).reason == "bad_mac"
    msg = signed(auth.Signer(KEY, TOPIC, clock), [1.0, 0, 0, 0, 0, 0])
    msg.header.stamp.nsecs += 1  # re-dated
    assert ver.check(msg).reason == "bad_mac"
    other_arm = signed(auth.Signer(KEY, "/SHER20" + TOPIC, clock), [1.0, 0, 0, 0, 0, 0])
    assert ver.check(other_arm).reason == "bad_mac"  # the MAC binds the topic
    garbage = twist_stamped()
    garbage.header.frame_id = f"{auth.TAG} {2**64} {'0' * 64}"
    assert ver.check(garbage).reason == "bad_mac"
    for frame in (f"{auth.TAG} \u00b2 {'0' * 64}", f"{auth.TAG} 1 {'\u00e9' * 64}"):
        garbage.header.frame_id = frame  # non-ASCII digits or MAC: dropped, never an exception
        assert not ver.check(garbage).ok
    assert ver.stats.accepted == 0 and not ver.check(plain).ok


def test_late_early_and_out_of_order_commands_are_dropped() -> None:
    clock = Clock()
    signer, ver = auth.Signer(KEY, TOPIC, clock), auth.Verifier(KEY, TOPIC, 0.2, clock)
    late = signed(signer, [1.0, 0, 0, 0, 0, 0])
    clock.t += int(0.25e9)
    assert ver.check(late).reason == "stale"
    early = signed(auth.Signer(KEY, TOPIC, lambda: clock.t + int(0.3e9)), [1.0, 0, 0, 0, 0, 0])
    assert ver.check(early).reason == "stale"
    first, second = signed(signer, [1.0, 0, 0, 0, 0, 0]), signed(signer, [2.0, 0, 0, 0, 0, 0])
    assert ver.check(second).ok
    assert ver.check(first).reason == "replay"  # older than the last accepted


def test_a_restarted_client_is_accepted_and_its_old_messages_are_not() -> None:
    clock = Clock()
    ver = auth.Verifier(KEY, TOPIC, clock_ns=clock)
    old = auth.Signer(KEY, TOPIC, clock)
    captured = signed(old, [5.0, 0, 0, 0, 0, 0])
    clock.t += 10**6
    assert ver.check(signed(old, [0.0] * 6)).ok
    clock.t += 10**6
    new = auth.Signer(KEY, TOPIC, clock)  # seq starts again at 1
    assert ver.check(signed(new, [1.0, 0, 0, 0, 0, 0])).ok
    assert ver.check(captured).reason == "replay"


def test_stamps_rise_even_when_the_clock_does_not() -> None:
    signer = auth.Signer(KEY, TOPIC, lambda: 10**18)
    stamps = [signer.fields(np.zeros(6))[1] for _ in range(3)]
    assert stamps == [10**18, 10**18 + 1, 10**18 + 2]


def test_key_from_env_or_file_and_bad_keys_in_one_line(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(auth.KEY_ENV, raising=False)
    path = tmp_path / "sub" / "key"
    with pytest.raises(ConfigError, match=f"no command key at {path}: start the robot side"):
        auth.load_key(path)
    key = auth.load_key(path, create=True)  # the robot side makes it
    assert len(key) == 32 and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert auth.load_key(path) == key
    monkeypatch.setenv(auth.KEY_FILE_ENV, str(path))
    assert auth.load_key() == key
    path.chmod(0o644)
    with pytest.raises(ConfigError, match=r"can be read by others \(mode 644\); run `chmod 600"):
        auth.load_key(path)
    monkeypatch.setenv(auth.KEY_ENV, "ab" * 16)
    assert auth.load_key() == bytes([0xAB]) * 16  # the variable, ahead of the file
    monkeypatch.setenv(auth.KEY_ENV, "ab" * 4)
    with pytest.raises(ConfigError, match="has 4 bytes; it needs at least 16"):
        auth.load_key()
    monkeypatch.setenv(auth.KEY_ENV, "not hex")
    with pytest.raises(ConfigError, match="is not hex digits"):
        auth.load_key()


def test_the_key_is_no_command_line_option() -> None:
    """Only a key *file* may be named on a command line (ps shows arguments to everyone)."""
    import argparse

    from sherlearn.commands import standin

    ap = argparse.ArgumentParser()
    standin.register(ap.add_subparsers())
    options = {o for a in ap._subparsers._group_actions[0].choices["standin"]._actions  # type: ignore[union-attr]
               for o in a.option_strings}
    assert "--key-file" in options and not any(o in options for o in ("--key", "--secret"))


def test_signed_json_resets_are_checked_like_commands() -> None:
    clock = Clock()
    topic = "/sherlearn/reset"
    text = auth.sign_json(KEY, topic, {"episode": 3, "seed": 7}, clock)
    got = auth.verify_json(KEY, topic, text, clock_ns=clock)
    assert got is not None and (got["episode"], got["seed"]) == (3, 7)
    assert auth.verify_json(KEY, topic, text, got["stamp_ns"], clock_ns=clock) is None  # replay
    assert auth.verify_json(KEY, "/other", text, clock_ns=clock) is None
    assert auth.verify_json(os.urandom(32), topic, text, clock_ns=clock) is None
    forged = text.replace('"seed": 7', '"seed": 8')
    assert forged != text and auth.verify_json(KEY, topic, forged, clock_ns=clock) is None
    for junk in ('{"episode": 3, "seed": 7}', "not json", "[]", '{"mac": 1, "stamp_ns": 0}'):
        assert auth.verify_json(KEY, topic, junk, clock_ns=clock) is None
    clock.t += int(5.1e9)
    assert auth.verify_json(KEY, topic, text, max_age_s=5.0, clock_ns=clock) is None  # old
