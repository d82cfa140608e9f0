"""Safety invariant 1: no code path commands a robot without the safety layer."""

import ast
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sherlearn
import sherlearn.env  # noqa: F401
from sherlearn.errors import SafetyBypassError
from sherlearn.robot.sim.pair import SimPair
from sherlearn.safety import SafetyLayer
from sherlearn.safety.command import SafeCommand

PKG = Path(sherlearn.__file__).parent
# lerobot's plugins (lerobot-record, -teleoperate, -replay drive the pair through them); their
# code is in sherlearn/lerobot_plugins, scanned with the package
PLUGINS = tuple(PKG.parent / p for p in ("lerobot_robot_sher", "lerobot_teleoperator_sher",
                                         "lerobot_env_sher"))

# The robot side of the boundary: code that plays the physical robot and its servo.
ROBOT_SIDE = {"robot/sim/pair.py", "env/standin.py"}


def sources() -> list[tuple[str, Path]]:
    """(name, path) of every scanned file: sherlearn's relative to the package, the plugins'
    relative to the repository."""
    files = [(p.relative_to(PKG).as_posix(), p) for p in PKG.rglob("*.py")]
    for root in PLUGINS:
        files += [(p.relative_to(PKG.parent).as_posix(), p) for p in root.rglob("*.py")]
    return files


def calls_to(attr: str) -> list[tuple[str, int]]:
    found = []
    for rel, path in sources():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
                if name == attr:
                    found.append((rel, node.lineno))
    return found


def test_the_scan_covers_the_lerobot_plugins() -> None:
    names = {rel for rel, _ in sources()}
    for root in PLUGINS:
        assert f"{root.name}/__init__.py" in names, f"{root} is not scanned"
    assert "lerobot_plugins/robot.py" in names


def test_a_command_is_built_only_in_safety_command() -> None:
    sites = {p for p, _ in calls_to("SafeCommand")} - {"safety/command.py"}
    assert not sites, sites


def test_commands_are_minted_only_by_the_safety_layer() -> None:
    sites = {p for p, _ in calls_to("mint")}
    assert sites == {"safety/layer.py"}, sites


def test_servo_is_driven_only_on_the_robot_side() -> None:
    sites = {p for p, _ in calls_to("_drive")}
    assert sites <= ROBOT_SIDE, sites
    for rel, path in sources():
        if rel not in ROBOT_SIDE:
            assert ".ctrl[" not in path.read_text(), f"{rel} writes MuJoCo controls"


def test_a_command_cannot_be_forged() -> None:
    with pytest.raises(SafetyBypassError):
        SafeCommand({"right": np.zeros(5), "left": np.zeros(5)}, 0.0, object())
    sim = SimPair()
    with pytest.raises(SafetyBypassError, match="SafeCommand"):
        sim.apply({"right": np.ones(5), "left": np.ones(5)})  # type: ignore[arg-type]


def test_every_env_step_goes_through_the_safety_layer(monkeypatch) -> None:
    seen = {"tick": 0, "drive": 0}
    tick, drive = SafetyLayer.tick, SimPair._drive

    def counting_tick(self, *a, **k):
        seen["tick"] += 1
        return tick(self, *a, **k)

    def counting_drive(self, qd):
        seen["drive"] += 1
        return drive(self, qd)

    monkeypatch.setattr(SafetyLayer, "tick", counting_tick)
    monkeypatch.setattr(SimPair, "_drive", counting_drive)
    env = gym.make("sherlearn/VesselFollowing-v0", time_limit_s=0.5)
    env.reset(seed=0)
    for _ in range(20):
        env.step(env.action_space.sample())
    assert seen == {"tick": 20, "drive": 20}
