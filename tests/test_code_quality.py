"""The linters the project is configured with stay clean: ruff everywhere, mypy on the package,
--strict on the safety layer and the kinematics (pyproject.toml)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def test_ruff_is_clean() -> None:
    res = run("ruff", "check", "sherlearn", "tests", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_strict_on_the_safety_layer_and_kinematics() -> None:
    res = run("mypy", "sherlearn/safety", "sherlearn/kinematics.py")
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_on_the_whole_package() -> None:
    res = run("mypy", "sherlearn")
    assert res.returncode == 0, res.stdout + res.stderr
