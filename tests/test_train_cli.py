"""``sherlearn train``: determinism, resume, one-line errors, accelerate across 2 processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _policy_data import record_scripted
from safetensors.torch import load_file

from sherlearn.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_scripted(tmp_path_factory.mktemp("cli") / "demos", [0, 1], time_limit_s=1.0)


def _bc(demos: Path, out: Path, *extra: str) -> int:
    return main(["train", "--dataset", str(demos), "--policy", "bc", "--output", str(out),
                 "--no-progress", "--batch-size", "32", *extra])


def _weights(folder: Path) -> dict:
    return load_file(str(folder / "model.safetensors"))


def test_deterministic_under_a_seed(demos: Path, tmp_path: Path) -> None:
    assert _bc(demos, tmp_path / "a", "--steps", "15", "--seed", "3") == 0
    assert _bc(demos, tmp_path / "b", "--steps", "15", "--seed", "3") == 0
    assert _bc(demos, tmp_path / "c", "--steps", "15", "--seed", "4") == 0
    a, b, c = (_weights(tmp_path / n) for n in "abc")
    assert all((a[k] == b[k]).all() for k in a)
    assert any(not (a[k] == c[k]).all() for k in a if "norm" not in k)


def test_resume_equals_uninterrupted(demos: Path, tmp_path: Path) -> None:
    const = ("--schedule", "constant", "--seed", "1")
    assert _bc(demos, tmp_path / "full", "--steps", "20", *const) == 0
    assert _bc(demos, tmp_path / "part", "--steps", "10", *const) == 0
    assert _bc(demos, tmp_path / "part", "--steps", "20", "--resume", *const) == 0
    full, part = _weights(tmp_path / "full"), _weights(tmp_path / "part")
    for k in full:
        assert (full[k] - part[k]).abs().max() < 1e-6, k
    log = json.loads((tmp_path / "part" / "train_log.json").read_text())
    assert log["steps"] == 20


def test_loss_falls(demos: Path, tmp_path: Path) -> None:
    assert _bc(demos, tmp_path / "bc", "--steps", "150") == 0
    log = json.loads((tmp_path / "bc" / "train_log.json").read_text())
    assert log["loss_last_20"] < 0.5 * log["loss_first_20"]


@pytest.mark.parametrize("argv,needle", [
    (["--policy", "bc", "--output", "OUT"], "needs --dataset"),
    (["--policy", "bc", "--dataset", "MISSING", "--output", "OUT"], "not a LeRobot dataset"),
    (["--policy", "bc", "--dataset", "DEMOS", "--output", "OUT", "--steps", "0"], "--steps"),
    (["--policy", "bc", "--dataset", "DEMOS", "--output", "OUT", "--resume"], "no checkpoint"),
    (["--policy", "bc", "--dataset", "DEMOS", "--output", "OUT", "--fps", "30"], "--fps"),
])
def test_bad_input_is_one_line(demos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               argv: list[str], needle: str) -> None:
    sub = {"OUT": str(tmp_path / "out"), "MISSING": str(tmp_path / "none"), "DEMOS": str(demos)}
    rc = main(["train", *[sub.get(a, a) for a in argv], "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and len(err.splitlines()) == 1, err


def test_accelerate_launch_two_cpu_processes(demos: Path, tmp_path: Path) -> None:
    out = tmp_path / "ddp"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    env.pop("ACCELERATE_CONFIG_FILE", None)
    cmd = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu", "--num_processes",
           "2", "--num_machines", "1", "--mixed_precision", "no", "--dynamo_backend", "no",
           "--main_process_port", "29613",
           "-m", "sherlearn.cli", "train", "--dataset", str(demos), "--policy", "bc",
           "--output", str(out), "--steps", "12", "--batch-size", "16", "--no-progress"]
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr[-2000:]
    log = json.loads((out / "train_log.json").read_text())
    assert log["num_processes"] == 2 and log["steps"] == 12
    assert proc.stdout.count("trained bc") == 1  # the main process reports
    from sherlearn.policies.loader import load_policy

    load_policy(out)
