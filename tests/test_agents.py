"""sherlearn.agents: one registry of who drives, one spelling, and the CLI on it."""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sherlearn.agents import (
    AgentConfig,
    AgentContext,
    CheckpointConfig,
    DeviceConfig,
    FactoryConfig,
    OperatorConfig,
    RandomConfig,
    ScriptedConfig,
    agent_choices,
    agent_names,
    make_agent,
    parse_agent,
    register_agent,
)
from sherlearn.cli import main
from sherlearn.errors import ConfigError


def test_every_spelling_parses_to_its_config_and_back(tmp_path: Path) -> None:
    cases = {
        "scripted": ScriptedConfig(), "random": RandomConfig(),
        "operator:bmat:sitting": OperatorConfig("bmat", "sitting", 0),
        "operator:bmac:standing:7": OperatorConfig("bmac", "standing", 7),
        "device:spacemouse:none": DeviceConfig("spacemouse", "none"),
        "mypkg.mod:make": FactoryConfig("mypkg.mod:make"),
        f"checkpoint:{tmp_path}": CheckpointConfig(str(tmp_path)),
    }
    for spec, want in cases.items():
        got = parse_agent(spec)
        assert got == want, spec
        assert parse_agent(got.spec()) == got
        assert pickle.loads(pickle.dumps(got)) == got and hash(got) == hash(want)
    assert parse_agent(str(tmp_path)) == CheckpointConfig(str(tmp_path))  # a bare folder
    assert parse_agent("operator:BMAT:Sitting") == OperatorConfig("bmat", "sitting")
    assert agent_names()[:6] == ["scripted", "random", "operator", "device", "checkpoint",
                                 "factory"]


def test_the_choices_come_from_the_registry() -> None:
    from sherlearn.teleop.operators import MODES, POSTURES

    text = agent_choices()
    assert text.startswith("scripted, random, operator:")
    assert all(m in text for m in (*MODES, *POSTURES))
    assert "checkpoint:DIR" in text and "package.module:factory" in text


@pytest.mark.parametrize("spec,needle", [
    ("telepathy", "unknown agent 'telepathy'"),
    ("missing/ckpt", "no such folder"),
    ("operator:bmat:lying", "operator:bmat|bmac:sitting|standing"),
    ("operator:bmat:sitting:x", "SURGEON_SEED"),
    ("device:telepathy", "unknown right device"),
    ("scripted:3", "takes no arguments"),
    ("checkpoint:/no/such/dir", "no such folder"),
])
def test_bad_specs_say_what_to_pass(spec: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=None) as err:
        parse_agent(spec)
    assert needle in str(err.value)


def test_operator_agent_is_the_simulated_surgeon_seeded_like_eval() -> None:
    from sherlearn.teleop.operators import make_operator

    op = make_agent(parse_agent("operator:bmac:sitting:3"), seed=11, control_dt_s=0.01)
    ref = make_operator("bmac", "sitting", seed=3, control_dt_s=0.01)
    ref.reset(seed=11)
    assert type(op) is type(ref) and op.seed == ref.seed == 11
    assert op.cruise_mps == ref.cruise_mps and callable(op.before_step)


def test_random_agent_is_seeded() -> None:
    obs: dict[str, Any] = {}
    a = make_agent(RandomConfig(), seed=5)(obs)
    b = make_agent(RandomConfig(), seed=5)(obs)
    assert a.shape == (12,) and np.array_equal(a, b)


def test_a_plug_in_registers_on_the_class_like_lerobot_configs() -> None:
    @AgentConfig.register_subclass("test-still")
    @dataclass(frozen=True)
    class StillConfig(AgentConfig):
        usage = "test-still[:GAIN]"
        gain: float = 0.0

        @classmethod
        def from_args(cls, args: str | None) -> AgentConfig:
            return cls(float(args) if args else 0.0)

        def build(self, ctx: AgentContext) -> Any:
            return lambda obs: np.full(12, self.gain, np.float32)

    try:
        assert AgentConfig.get_choice_class("test-still") is StillConfig
        assert "test-still[:GAIN]" in agent_choices()
        agent = make_agent(parse_agent("test-still:0.5"))
        assert agent({})[0] == np.float32(0.5)
    finally:
        AgentConfig._choices.pop("test-still")


def test_a_bare_factory_and_a_module_factory_get_the_context(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    seen: list[AgentContext] = []
    register_agent("test-ctx", lambda ctx: seen.append(ctx) or (lambda obs: np.zeros(12)))
    try:
        make_agent(parse_agent("test-ctx"), seed=4, control_dt_s=0.02, mode="bmac")
        assert seen == [AgentContext(4, 0.02, "bmac", "sitting")]
    finally:
        AgentConfig._choices.pop("test-ctx")
    (tmp_path / "ctx_pol.py").write_text(
        "import numpy as np\n"
        "def with_ctx(ctx):\n    return lambda obs: np.full(12, ctx.seed, np.float32)\n"
        "def bare():\n    return lambda obs: np.ones(12, np.float32)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert make_agent(parse_agent("ctx_pol:with_ctx"), seed=3)({})[0] == 3
    assert make_agent(parse_agent("ctx_pol:bare"), seed=3)({})[0] == 1


def test_a_registered_name_cannot_be_taken_by_another_class() -> None:
    with pytest.raises(ConfigError, match="registered already"):
        @AgentConfig.register_subclass("scripted")
        @dataclass(frozen=True)
        class Other(AgentConfig):
            pass


def _stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines()
            if ln.strip() and not ln.startswith("episodes")]


def test_eval_takes_agent_and_the_old_policy_with_one_deprecation_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    base = ["--episodes", "1", "--workers", "1", "--time-limit-s", "0.3", "--no-figures"]
    assert main(["eval", "--agent", "operator:bmat:sitting", "--output", str(tmp_path / "a"),
                 *base]) == 0
    assert not [ln for ln in _stderr_lines(capsys) if "deprecated" in ln]
    assert main(["eval", "--policy", "operator:bmat:sitting", "--output", str(tmp_path / "b"),
                 *base]) == 0
    dep = [ln for ln in _stderr_lines(capsys) if "deprecated" in ln]
    assert dep == ["sherlearn eval: --policy is deprecated; use --agent operator:bmat:sitting"]
    a, b = (json.loads((tmp_path / x / "metrics.json").read_text()) for x in "ab")
    assert a == b
    assert main(["eval", "--agent", "scripted", "--policy", "scripted", "--output",
                 str(tmp_path / "c"), *base]) == 2


def test_record_old_spellings_are_aliases(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from sherlearn.cli import build_parser
    from sherlearn.commands.record import _who

    parser = build_parser()

    def who(*argv: str) -> Any:
        return _who(parser.parse_args(["record", "--root", str(tmp_path), *argv]))

    w = who("--operator", "simulated", "--mode", "bmac", "--posture", "standing", "--seed", "3")
    assert w.agent == OperatorConfig("bmac", "standing", 3) and w.label == "simulated"
    assert w.note == ("--operator simulated --mode/--posture",
                      "--agent operator:bmac:standing:3")
    w = who("--agent", "operator:bmac:standing")
    assert (w.agent, w.label, w.mode, w.posture, w.note) == (
        OperatorConfig("bmac", "standing"), "operator:bmac:standing", "bmac", "standing", None)
    assert who().agent == parse_agent("expert") and who().note is None  # issue 16's default
    assert who("--operator", "scripted").note == ("--operator", "--agent scripted")
    with pytest.raises(ConfigError, match="--operator"):
        who("--operator", "nobody")


def test_teleop_old_operator_spelling_is_an_alias(capsys: pytest.CaptureFixture[str]) -> None:
    from sherlearn.cli import build_parser
    from sherlearn.commands.teleop import _who

    parser = build_parser()
    agent, note = _who(parser.parse_args(["teleop", "--operator", "bmac:standing", "--seed",
                                          "2"]))
    assert agent == OperatorConfig("bmac", "standing", 2)
    assert note == ("--operator", "--agent operator:bmac:standing:2")
    agent, note = _who(parser.parse_args(["teleop", "--right", "spacemouse", "--left", "none",
                                          "--lenient"]))
    assert agent == DeviceConfig("spacemouse", "none", strict=False) and note is None
    assert main(["teleop", "--agent", "operator:bmat:sitting", "--headless", "--duration",
                 "0.2"]) == 0
    assert "trial 1" in capsys.readouterr().out


def test_safety_choices_come_from_safety_mode() -> None:
    from sherlearn.cli import build_parser
    from sherlearn.safety import SafetyMode

    parser = build_parser()
    for name in ("eval", "record", "teleop", "study"):
        action = next(a for a in parser.commands[name]._actions if a.dest == "safety")
        assert tuple(action.choices or ()) == SafetyMode.names(), name
