"""The safety layer takes its configuration from its caller; its defaults come from
sherlearn.params (one source of truth); the modes are one enum the CLIs derive choices from."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sherlearn import params
from sherlearn.errors import ConfigError
from sherlearn.safety import AfcConfig, GuardConfig, SafetyConfig, SafetyLayer, SafetyMode


def test_modes_and_their_names() -> None:
    assert SafetyMode.names() == ("paper", "barrier", "off")
    assert SafetyMode.parse("paper") is SafetyMode.PAPER
    with pytest.raises(ConfigError, match="paper, barrier, off"):
        SafetyMode.parse("fast")


def test_defaults_are_the_params_constants() -> None:
    assert AfcConfig().threshold_n == params.AFC_THRESHOLD_N
    assert GuardConfig().force_limit_n == params.SCLERA_LIMIT_N
    layer = SafetyLayer()
    assert layer.dt == params.CONTROL_DT_S
    assert all(a.dt == params.CONTROL_DT_S for a in layer.arms.values())
    assert GuardConfig().near_speed_mps() == GuardConfig().near_speed_mps(params.CONTROL_DT_S)


def test_the_caller_hands_the_layer_its_settings() -> None:
    cfg = SafetyConfig(afc=AfcConfig(k_f=0.3, gamma=5.0, threshold_n=0.08), stale_after_s=0.02)
    layer = SafetyLayer("paper", 0.02, cfg)
    for arm in layer.arms.values():
        assert arm.config.mode is SafetyMode.PAPER  # the mode argument wins
        assert arm.config.afc == cfg.afc and arm.config.stale_after_s == 0.02
        assert arm.dt == 0.02
        assert all(ax.config is arm.config.afc for ax in arm.axes)


def test_the_environment_passes_its_config_through() -> None:
    from sherlearn.env.factory import EnvConfig, make_env

    cfg = SafetyConfig(afc=AfcConfig(k_f=0.03, gamma=80.0))
    env = make_env(EnvConfig(safety="paper", safety_config=cfg, time_limit_s=1.0))
    try:
        assert env.loop.safety is env.safety
        assert env.safety.mode is SafetyMode.PAPER
        assert env.safety.dt == env.control_dt_s
        assert all(a.config.afc == cfg.afc for a in env.safety.arms.values())
    finally:
        env.close()


def test_importing_the_safety_layer_pulls_in_no_environment_or_simulator() -> None:
    code = ("import sys, sherlearn.safety; "
            "bad = [m for m in sys.modules if m.startswith(('sherlearn.env', 'sherlearn.robot', "
            "'mujoco', 'gymnasium'))]; print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
