"""Input devices: one protocol; a missing driver or a stopped stream stops its arm, says why."""

import importlib
import sys
import time
import types

import gymnasium as gym
import numpy as np
import pytest

import sherlearn.env  # noqa: F401
from sherlearn.cli import main
from sherlearn.env import ENV_ID
from sherlearn.errors import ConfigError, MissingDependencyError
from sherlearn.teleop.bmat import BmatConfig
from sherlearn.teleop.devices import DeviceTeleop, make_device
from sherlearn.teleop.devices.keyboard import ENTER, KP_6, KP_ENTER, RIGHT, KeyboardDevice
from sherlearn.teleop.devices.network import NetworkDevice, StreamMessage, StreamSender
from sherlearn.teleop.devices.phantom import PhantomDevice

K = (0.1, 0.1, 0.1, 0.5, 0.5, 0.5)


@pytest.fixture
def obs():
    env = gym.make(ENV_ID, time_limit_s=1.0).unwrapped
    o, _ = env.reset(seed=0)
    yield o
    env.close()


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_phantom_without_pyopenhaptics_says_how_to_install() -> None:
    if importlib.util.find_spec("pyOpenHaptics") is not None:
        pytest.skip("pyopenhaptics is installed here")
    with pytest.raises(MissingDependencyError, match="pip install pyopenhaptics"):
        PhantomDevice().open()


def test_phantom_without_its_driver_says_so(monkeypatch) -> None:
    import sherlearn.teleop.devices.phantom as ph

    def fake_import(name):
        raise OSError("libHD.so: cannot open shared object file")

    monkeypatch.setattr(ph.importlib, "import_module", fake_import)
    with pytest.raises(MissingDependencyError, match="OpenHaptics driver.*libHD"):
        PhantomDevice().open()


def test_missing_driver_stops_only_its_arm_and_says_why(obs) -> None:
    clock = Clock()
    kb = KeyboardDevice()
    teleop = DeviceTeleop({"right": PhantomDevice("right"), "left": kb},
                          {a: BmatConfig(scaling=K) for a in ("right", "left")},
                          strict=False, clock=clock)
    teleop.open()
    kb.on_key(KP_ENTER)  # left engaged
    twists = []
    for k in range(5):
        clock.t = 0.01 * k
        kb.on_key(KP_6, clock.t)
        twists.append(teleop(obs))
    tw = np.array(twists)
    assert np.all(tw[:, :6] == 0.0)
    assert "pyopenhaptics" in teleop.status["right"] or "OpenHaptics" in teleop.status["right"]
    assert np.abs(tw[-1, 6:9]).max() > 0.0  # the left arm still moves
    with pytest.raises(MissingDependencyError):
        DeviceTeleop({"right": PhantomDevice("right")}, strict=True).open()


def test_a_device_that_raises_while_reading_stops_its_arm(obs) -> None:
    class Broken:
        name, arms = "broken", ("right",)

        def open(self):
            pass

        def close(self):
            pass

        def read(self, t):
            raise OSError("USB unplugged")

    teleop = DeviceTeleop({"right": Broken()})
    teleop.open()
    assert np.all(teleop(obs) == 0.0)
    assert "USB unplugged" in teleop.status["right"]
    assert teleop.status["left"] == "no device"


@pytest.mark.parametrize("name,pip", [("spacemouse", "pyspacemouse"), ("gamepad", "pygame")])
def test_optional_packages_are_named(name, pip) -> None:
    if importlib.util.find_spec(pip) is not None:
        pytest.skip(f"{pip} installed")
    with pytest.raises(MissingDependencyError, match=f"pip install {pip}"):
        make_device(name).open()
    with pytest.raises(ConfigError, match="choose one of"):
        make_device("trackball")


def test_spacemouse_mapping_and_deadman(monkeypatch, obs) -> None:
    state = types.SimpleNamespace(x=0.5, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0, buttons=[1])
    fake = types.SimpleNamespace(open=lambda: True, read=lambda: state, close=lambda: None)
    monkeypatch.setitem(sys.modules, "pyspacemouse", fake)
    clock = Clock()
    teleop = DeviceTeleop({"right": make_device("spacemouse", arm="right")},
                          {"right": BmatConfig(scaling=K)}, clock=clock)
    teleop.open()
    out = []
    for k in range(4):
        clock.t = 0.01 * k
        out.append(teleop(obs))
    from sherlearn.teleop.devices.base import tool_rotations

    r = tool_rotations(obs)["right"]
    np.testing.assert_allclose(r @ out[-1][:3], [0.1 * 0.5 * 0.02, 0, 0], atol=1e-9)
    state.buttons = [0]
    clock.t = 0.05
    assert np.all(teleop(obs)[:6] == 0.0) and "clutch" in teleop.status["right"]


def test_keyboard_drives_each_arm_only_when_engaged(obs) -> None:
    kb = KeyboardDevice(speed_mps=0.01)
    clock = Clock()
    teleop = DeviceTeleop({"right": kb, "left": kb}, {a: BmatConfig(scaling=K)
                                                      for a in ("right", "left")}, clock=clock)
    teleop.open()
    kb.on_key(RIGHT, 0.0)
    teleop(obs)
    clock.t = 0.01
    assert np.all(teleop(obs) == 0.0)  # not engaged yet
    kb.on_key(ENTER)
    for k in range(2, 5):
        clock.t = 0.01 * k
        kb.on_key(RIGHT, clock.t)
        tw = teleop(obs)
    assert np.linalg.norm(tw[:3]) == pytest.approx(0.1 * 0.01, rel=1e-6)
    assert np.all(tw[6:] == 0.0)


KEY = b"a test key of 32 bytes, no more."


def _loopback() -> NetworkDevice:
    dev = NetworkDevice(host="127.0.0.1", port=0, timeout_s=0.15, key=KEY)
    dev.open()
    return dev


def test_network_stream_on_loopback_then_it_stops(obs) -> None:
    dev = _loopback()
    port = dev.address[1]
    sender = StreamSender("127.0.0.1", port, key=KEY)
    teleop = DeviceTeleop({"right": dev, "left": dev}, {a: BmatConfig(scaling=K)
                                                        for a in ("right", "left")})
    teleop.open()
    try:
        tw, t0 = None, time.time()
        for _ in range(6):  # right stylus at 10 mm/s along x_O; left holds still
            t = time.time()
            sender.send("right", [0.01 * (t - t0), 0, 0], pedal=0.9, t_s=t)
            sender.send("left", [0, 0, 0], t_s=t)
            time.sleep(0.01)
            tw = teleop(obs)
        from sherlearn.teleop.devices.base import tool_rotations

        r = tool_rotations(obs)["right"]
        np.testing.assert_allclose(r @ tw[:3], [0.1 * 0.01, 0, 0], atol=1e-9)
        assert teleop.status["right"] == "" and np.all(tw[6:] == 0)
        sender.send("right", [0.0008, 0, 0])
        time.sleep(0.3)  # the stream stops
        tw = teleop(obs)
        assert np.all(tw == 0.0)
        assert "stopped" in teleop.status["right"] and "timeout 0.15 s" in teleop.status["right"]
    finally:
        teleop.close()
        sender.close()


def test_network_rejects_bad_and_stale_datagrams() -> None:
    dev = _loopback()
    import socket

    from sherlearn.teleop.devices.auth import sign

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(b"not json" + sign(KEY, b"not json"), dev.address)  # signed, but not ours
        s.sendto(b'{"v": 2, "arm": "middle"}' + sign(KEY, b'{"v": 2, "arm": "middle"}'),
                 dev.address)
        s.sendto(b"x" * 10, dev.address)  # shorter than a tag
        now = time.time()
        good = StreamMessage("right", 5, now, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), True, 1.0)
        old = StreamMessage("right", 4, now, (0.01, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), True, 1.0)
        s.sendto(good.encode(KEY), dev.address)
        s.sendto(old.encode(KEY), dev.address)  # out of order: taken as seen, not as newest
        time.sleep(0.02)
        rd = dev.read(0.0)
        assert dev.drops.malformed == 3 and dev.drops.total == 3 and "arm" not in dev.last_error
        assert dev.accepted == 2 and dev.late == 1
        assert rd["right"].sample is not None and rd["right"].sample.t_s == now
        assert rd["left"].sample is None and "no valid message" in rd["left"].reason
        assert "3 malformed" in rd["left"].reason
        with pytest.raises(ValueError, match="unit quaternion"):
            StreamMessage.decode(b'{"v":2,"arm":"left","seq":1,"t":0,"p":[0,0,0],'
                                 b'"q":[2,0,0,0],"engaged":true,"pedal":1}')
        with pytest.raises(ValueError, match="seq"):
            StreamMessage.decode(b'{"v":2,"arm":"left","seq":1.5,"t":0,"p":[0,0,0],'
                                 b'"q":[1,0,0,0],"engaged":true,"pedal":1}')
    finally:
        s.close()
        dev.close()


def test_teleop_command_without_display_fails_clearly(monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert main(["teleop"]) == 2
    err = capsys.readouterr().err
    assert "needs a display" in err and "--headless" in err and err.count("\n") == 1


def test_teleop_command_headless_with_a_simulated_operator(capsys) -> None:
    assert main(["teleop", "--operator", "bmat:sitting", "--headless", "--duration", "1"]) == 0
    out = capsys.readouterr().out
    assert "right sclera force" in out and "trial 1" in out


def test_teleop_command_network_stream_stops_the_arm(monkeypatch, capsys) -> None:
    import socket

    from sherlearn.teleop.devices.auth import KEY_ENV

    monkeypatch.setenv(KEY_ENV, KEY.decode())
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc = main(["teleop", "--right", "network", "--left", "none", "--headless",
               "--listen", f"127.0.0.1:{port}", "--duration", "0.3"])
    assert rc == 0
    assert "right holds: network: no valid message" in capsys.readouterr().out


def test_teleop_command_keeps_simulated_surgeons_off_the_real_pair(capsys) -> None:
    pytest.importorskip("sherlearn.env.factory")
    assert main(["teleop", "--robot", "ros", "--operator", "bmat:sitting", "--headless"]) == 2
    assert "simulated pair only" in capsys.readouterr().err
