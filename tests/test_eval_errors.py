"""Bad input to eval, report and study: a one-line error and exit code 2, before any rollout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sherlearn.cli import main


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"sherlearn {command}: error: "), lines[0]
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _eval(tmp_path: Path, policy: str, *extra: str) -> int:
    return main(["eval", "--policy", policy, "--episodes", "1", "--output",
                 str(tmp_path / "out"), "--workers", "1", "--time-limit-s", "0.2", *extra])


def test_unknown_policy_string(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _eval(tmp_path, "telepathy") == 2
    _one_line_error(capsys, "eval", "unknown policy 'telepathy'", "scripted, random")
    assert not (tmp_path / "out").exists()


def test_missing_checkpoint_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _eval(tmp_path, str(tmp_path / "no" / "such")) == 2
    _one_line_error(capsys, "eval", "no such folder")


def test_factory_that_fails_to_import(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    assert _eval(tmp_path, "no_such_package_xyz.policy:make") == 2
    _one_line_error(capsys, "eval", "cannot import module 'no_such_package_xyz.policy'")
    (tmp_path / "broken_pol.py").write_text("import numpy as np\nraise RuntimeError('boom')\n")
    (tmp_path / "empty_pol.py").write_text("x = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert _eval(tmp_path, "broken_pol:make") == 2
    _one_line_error(capsys, "eval", "RuntimeError", "boom")
    assert _eval(tmp_path, "empty_pol:make") == 2
    _one_line_error(capsys, "eval", "no callable 'make'")


def test_checkpoint_for_other_features(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("sherlearn.policies.loader",
                        reason="the training module's checkpoint loader is not in this build")
    ckpt = tmp_path / "ckpt"
    ckpt.mkdir()
    (ckpt / "config.json").write_text(json.dumps({
        "format": "sherlearn-policy", "version": 1, "kind": "bc",
        "features": {"inputs": {"observation.state": {"shape": [7], "names": None}},
                     "action": {"shape": [12], "names": None}},
    }))
    (ckpt / "model.safetensors").write_bytes(b"")
    assert _eval(tmp_path, str(ckpt)) == 2
    _one_line_error(capsys, "eval", "observation.state", "(7,)")


def test_folder_that_is_not_a_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    pytest.importorskip("sherlearn.policies.loader",
                        reason="the training module's checkpoint loader is not in this build")
    (tmp_path / "junk").mkdir()
    assert _eval(tmp_path, str(tmp_path / "junk")) == 2
    _one_line_error(capsys, "eval", "not a policy checkpoint")


def test_bad_operator_spec_and_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _eval(tmp_path, "operator:bmat:lying") == 2
    _one_line_error(capsys, "eval", "operator:bmat|bmac:sitting|standing")
    assert _eval(tmp_path, "scripted", "--workers", "0") == 2
    _one_line_error(capsys, "eval", "--workers")
    assert main(["eval", "--policy", "scripted", "--episodes", "0", "--output",
                 str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "eval", "--episodes")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    assert _eval(tmp_path, "scripted", "--record", str(tmp_path / "full")) == 2
    _one_line_error(capsys, "eval", "not empty")


def _empty_dataset(root: Path) -> Path:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sherlearn.features import lerobot_features

    ds = LeRobotDataset.create(repo_id="local/empty", fps=100, root=root,
                               features=lerobot_features(), use_videos=False)
    ds.finalize()
    return root


def test_report_on_an_empty_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _empty_dataset(tmp_path / "empty")
    capsys.readouterr()
    assert main(["report", str(root), "--output", str(tmp_path / "rep")]) == 2
    _one_line_error(capsys, "report", "no episodes")


def test_report_on_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(tmp_path / "nothing"), "--output", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "report", "does not exist")
    (tmp_path / "plain").mkdir()
    assert main(["report", str(tmp_path / "plain"), "--output", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "report", "neither an eval output")
    (tmp_path / "ev").mkdir()
    (tmp_path / "ev" / "metrics.json").write_text(json.dumps({"per_episode": []}))
    assert main(["report", str(tmp_path / "ev"), "--output", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "report", "no per_episode")


def test_report_on_a_dataset_without_sclera_force(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset.create(repo_id="local/x", fps=100, root=tmp_path / "d", use_videos=False,
                               features={"observation.tip_force": {
                                   "dtype": "float32", "shape": (6,), "names": None}})
    for _ in range(3):
        ds.add_frame({"observation.tip_force": np.zeros(6, np.float32), "task": "t"})
    ds.save_episode()
    ds.finalize()
    capsys.readouterr()  # lerobot's own progress output
    assert main(["report", str(tmp_path / "d"), "--output", str(tmp_path / "r")]) == 2
    _one_line_error(capsys, "report", "observation.sclera_force")


def test_study_bad_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "--output", str(tmp_path), "--days", "0"]) == 2
    _one_line_error(capsys, "study", "--days")
    assert main(["study", "--output", str(tmp_path), "--conditions", "kneeling_BMAT"]) == 2
    _one_line_error(capsys, "study", "sitting_BMAC")
