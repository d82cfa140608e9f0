"""``train --std-floor``: each input normalised by at least its stated floor.

Checked against lerobot's ``meta/stats.json`` read as JSON (the dataset's own spread) and the
floors' table, on the checkpoint's saved normaliser."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from safetensors.torch import load_file  # noqa: E402

from sherlearn import cli  # noqa: E402
from sherlearn.policies.checkpoint import read_config  # noqa: E402
from sherlearn.policies.inputs import STD_FLOORS, std_floor  # noqa: E402

FLAGS = ["--no-log", "--no-keyboard", "--no-progress"]
TINY = ["--steps", "3", "--batch-size", "8", "--no-progress", "--val-episodes", "0"]


def test_floors_by_name() -> None:
    assert std_floor("left_tip_py") == std_floor("right_insertion_depth") == 5e-4
    assert std_floor("right_x") == 5e-4 and std_floor("right_x_vel") == 5e-4
    assert std_floor("right_yaw") == std_floor("left_shaft_z") == 1e-2
    assert std_floor("target_du") == std_floor("tip_v") == 2e-2
    assert std_floor("right_Fx") == 5e-3
    assert std_floor("target_seen") == std_floor("vessels_done") == 0.0  # flags: none
    assert all(f > 0 for _, f, _ in STD_FLOORS)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("floor") / "demos"
    assert cli.main(["record", "--root", str(root), "--episodes", "2", "--episode-time-s", "0.3",
                     *FLAGS]) == 0
    return root


def _std(out: Path, key: str) -> np.ndarray:
    return load_file(str(out / "model.safetensors"))[f"norm.{key.replace('.', '__')}_std"].numpy()


def test_the_checkpoint_normalises_by_the_floor_where_the_data_varied_less(
        data: Path, tmp_path: Path) -> None:
    plain, floored = tmp_path / "plain", tmp_path / "floored"
    for out, extra in ((plain, []), (floored, ["--std-floor"])):
        assert cli.main(["train", "--policy", "bc", "--dataset", str(data), "--output", str(out),
                         *TINY, *extra]) == 0
    stats = json.loads((data / "meta" / "stats.json").read_text())
    info = json.loads((data / "meta" / "info.json").read_text())
    parts = read_config(floored)["selection"]["parts"]
    want = []
    for key, names in parts:
        have = info["features"][key]["names"]
        std = np.asarray(stats[key]["std"], dtype=np.float32)
        want += [max(float(std[have.index(n)]), std_floor(n)) for n in names]
    got = _std(floored, "observation.state")
    np.testing.assert_allclose(got, np.asarray(want, dtype=np.float32), rtol=1e-6)
    raw = _std(plain, "observation.state")
    assert (got >= raw).all() and (got > raw).any()  # 0.3 s of demos: some barely moved
    force = np.asarray(stats["observation.sclera_force"]["std"], dtype=np.float32)
    np.testing.assert_allclose(_std(floored, "observation.sclera_force"),
                               np.maximum(force, 5e-3), rtol=1e-6)
    np.testing.assert_allclose(_std(floored, "action"), _std(plain, "action"))  # outputs as-is


def test_rl_refuses_the_supervised_input_flags(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    for flags in (["--std-floor"], ["--add-input", "observation.joint_velocity"],
                  ["--privileged"]):
        assert cli.main(["train", "--policy", "sac", "--output", str(tmp_path / "rl"),
                         *flags]) == 2
        err = capsys.readouterr().err
        assert f"{flags[0]}: only bc, act and diffusion read them" in err, err


def test_action_norm_is_lerobots_and_refused_elsewhere(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """``--action-norm`` sets a lerobot policy's action mode; bc and the RL kinds refuse it."""
    for policy in ("bc", "sac"):
        assert cli.main(["train", "--policy", policy, "--dataset", str(tmp_path), "--output",
                         str(tmp_path / policy), "--action-norm", "quantiles"]) == 2
        err = capsys.readouterr().err
        assert "--action-norm: only lerobot's act and diffusion take it" in err, err


def test_resume_refuses_other_inputs_or_action_norm(data: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """``--resume`` with other --add-input / --privileged / --action-norm than the checkpoint's
    is refused before anything is built; the same flags continue it."""
    bc = tmp_path / "bc"
    extra = ["--add-input", "observation.joint_velocity"]
    base = ["train", "--dataset", str(data), "--policy", "bc", "--output", str(bc), *TINY]
    assert cli.main([*base, *extra]) == 0
    for flags, needle in (([], "--add-input none, the checkpoint ['observation.joint_velocity']"),
                          ([*extra, "--privileged"], "--privileged given")):
        assert cli.main([*base, "--resume", "--steps", "4", *flags]) == 2
        err = capsys.readouterr().err
        assert "--resume:" in err and needle in err, err
    assert cli.main([*base, "--resume", "--steps", "4", *extra]) == 0
    assert read_config(bc)["step"] == 4
    diff = tmp_path / "diffusion"
    dbase = ["train", "--dataset", str(data), "--policy", "diffusion", "--output", str(diff),
             *TINY, "--chunk", "8", "--n-action-steps", "4"]
    assert cli.main([*dbase, "--action-norm", "quantiles"]) == 0
    assert cli.main([*dbase, "--resume", "--steps", "4"]) == 2
    assert "--action-norm min_max, the checkpoint quantiles" in capsys.readouterr().err
    assert cli.main([*dbase, "--resume", "--steps", "4", "--action-norm", "quantiles"]) == 0
