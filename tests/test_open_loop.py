"""Held-out episodes and the open-loop action error per chunk slot.

The errors are checked against an independent path: the checkpoint loaded with load_policy and
asked for its action on each held-out frame read through lerobot's LeRobotDataset, and the
held-out episodes' mean action computed from those frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _policy_data import record_scripted

from sherlearn.cli import main
from sherlearn.errors import ConfigError
from sherlearn.policies.loader import load_policy
from sherlearn.train.config import default_val_episodes
from sherlearn.train.open_loop import GROUPS

TINY = ["--steps", "20", "--batch-size", "16", "--no-progress", "--privileged"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record_scripted(tmp_path_factory.mktemp("ol") / "demos", [0, 1, 2, 3, 4],
                           time_limit_s=0.3)


def _held_out_frames(root: Path, episode: int) -> list[dict[str, np.ndarray]]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/demos", root=root)
    rows = [i for i in range(len(ds)) if int(ds.hf_dataset[i]["episode_index"]) == episode]
    keys = ("observation.state", "observation.sclera_force", "action")
    return [{k: ds[i][k].numpy().astype(np.float32) for k in keys} for i in rows]


def test_default_hold_out() -> None:
    assert [default_val_episodes(n) for n in (1, 4, 5, 14, 15, 20, 100)] == [0, 0, 1, 1, 2, 2, 10]


@pytest.mark.parametrize("kind", ["bc", "act"])
def test_slot_zero_error_matches_the_loaded_policy(demos: Path, tmp_path: Path,
                                                   kind: str) -> None:
    out = tmp_path / kind
    extra = ["--chunk", "8", "--n-action-steps", "1"] if kind == "act" else ["--chunk", "3"]
    assert main(["train", "--dataset", str(demos), "--policy", kind, "--output", str(out),
                 *TINY, *extra]) == 0
    rep = json.loads((out / "open_loop.json").read_text())
    assert rep["episodes"] == [4] and (out / "open_loop.png").stat().st_size > 1000
    assert rep["offsets"] == list(range(8 if kind == "act" else 3))
    frames = _held_out_frames(demos, 4)
    assert rep["windows"] == len(frames)
    policy = load_policy(out)
    pred, true = [], np.stack([f["action"] for f in frames])
    for f in frames:
        policy.reset()
        pred.append(policy(f))
    err, base = np.abs(np.stack(pred) - true), np.abs(true.mean(0) - true)
    for g, s in GROUPS.items():
        np.testing.assert_allclose(rep["model"][g][0], err[:, s].mean(), rtol=1e-4, atol=1e-12)
        np.testing.assert_allclose(rep["baseline"][g][0], base[:, s].mean(), rtol=1e-4,
                                   atol=1e-12)
    cfg = json.loads((out / ("sherlearn.json" if kind == "act" else "config.json")).read_text())
    assert cfg["validation"]["episodes"] == [4]


def test_held_out_episodes_are_not_trained_on(demos: Path, tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from sherlearn.train import data

    drawn: list[np.ndarray] = []
    real = data.Columns.draw

    def spy(self: data.Columns, rng: np.random.Generator, size: int) -> np.ndarray:
        idx = real(self, rng, size)
        drawn.append(self.episode_index[idx])
        return idx

    monkeypatch.setattr(data.Columns, "draw", spy)
    assert main(["train", "--dataset", str(demos), "--policy", "bc", "--output",
                 str(tmp_path / "bc"), *TINY, "--val-episodes", "2"]) == 0
    seen = np.unique(np.concatenate(drawn))
    assert len(drawn) == 20 and set(seen.tolist()) == {0, 1, 2}
    assert json.loads((tmp_path / "bc" / "open_loop.json").read_text())["episodes"] == [3, 4]


def test_diffusion_horizon_is_seeded_and_history_kept(demos: Path, tmp_path: Path) -> None:
    out = tmp_path / "diffusion"
    args = ["train", "--dataset", str(demos), "--policy", "diffusion", "--steps", "4",
            "--batch-size", "8", "--chunk", "8", "--no-progress", "--privileged",
            "--save-every", "2"]
    assert main([*args, "--output", str(out)]) == 0
    assert main([*args, "--output", str(tmp_path / "again")]) == 0
    a = json.loads((out / "open_loop.json").read_text())
    b = json.loads((tmp_path / "again" / "open_loop.json").read_text())
    assert a["model"] == b["model"]
    assert a["offsets"] == list(range(-1, 7))  # n_obs_steps 2: the horizon starts at t-1
    assert [h["step"] for h in a["history"]] == [2, 4]


def test_off_and_too_many(demos: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                          ) -> None:
    assert main(["train", "--dataset", str(demos), "--policy", "bc", "--output",
                 str(tmp_path / "off"), *TINY, "--val-episodes", "0"]) == 0
    assert not (tmp_path / "off" / "open_loop.json").exists()
    capsys.readouterr()
    assert main(["train", "--dataset", str(demos), "--policy", "bc", "--output",
                 str(tmp_path / "all"), *TINY, "--val-episodes", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--val-episodes 5" in err[0]
    with pytest.raises(ConfigError):
        from sherlearn.train.config import TrainConfig

        TrainConfig(val_episodes=-1)
