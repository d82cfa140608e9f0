"""``sherlearn eval``: the metrics.json contract, recomputation from the --record dataset,
seeded determinism across worker counts, policy specs, videos."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from sherlearn.cli import main
from sherlearn.metrics import ARM_METRICS, aggregate, episode_metrics

EPISODES = 2
TIME_LIMIT = "3"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("eval")
    out, rec = base / "out", base / "rec"
    rc = main(["eval", "--policy", "scripted", "--episodes", str(EPISODES), "--output", str(out),
               "--record", str(rec), "--workers", "2", "--seed", "3",
               "--time-limit-s", TIME_LIMIT, "--safety", "paper"])
    assert rc == 0
    return out, rec


def test_metrics_json_has_the_contract_fields(run: tuple[Path, Path]) -> None:
    doc = json.loads((run[0] / "metrics.json").read_text())
    assert doc["episodes"] == EPISODES
    assert 0.0 <= doc["success_rate"] <= 1.0
    assert len(doc["success_rate_ci95"]) == 2
    assert isinstance(doc["completion_time_s"]["mean"], float)
    for arm in ("right", "left"):
        a = doc["arms"][arm]
        assert isinstance(a["sclera_force_mean_mN"]["mean"], float)
        assert isinstance(a["sclera_force_max_mN"]["max"], float)
        assert isinstance(a["pct_time_sclera_over_120mN"]["mean"], float)
        assert a["sclera_force_max_mN"]["max"] == max(
            e["arms"][arm]["sclera_force_max_mN"] for e in doc["per_episode"])
    seeds = [e["seed"] for e in doc["per_episode"]]
    assert seeds == [3, 4]  # episode k gets seed S + k
    for e in doc["per_episode"]:
        assert isinstance(e["success"], bool)
        assert set(ARM_METRICS) <= set(e["arms"]["right"]) and set(ARM_METRICS) <= set(
            e["arms"]["left"])
    assert doc["condition"] == {"policy": "scripted", "safety": "paper"}
    assert sorted(p.name for p in (run[0] / "figures").iterdir()) == [
        "force_trace_0000.png", "force_trace_0001.png"]
    assert len(list((run[0] / "traces").glob("*.npz"))) == EPISODES


def test_metrics_recomputed_from_the_recorded_dataset(run: tuple[Path, Path]) -> None:
    """Load the --record dataset with lerobot's own LeRobotDataset and recompute."""
    from sherlearn.record import load_dataset, read_conditions

    out, rec = run
    doc = json.loads((out / "metrics.json").read_text())
    ds = load_dataset(rec)
    assert ds.meta.total_episodes == EPISODES
    table = ds.hf_dataset.with_format("numpy")
    ep_index = np.asarray(table["episode_index"])
    conds = read_conditions(rec)
    recomputed = []
    for k in range(EPISODES):
        rows = np.flatnonzero(ep_index == k)
        cols = {key: np.stack(table[rows][key]) for key in (
            "observation.sclera_force", "observation.tip_force", "observation.handle_wrench",
            "safety.afc_active", "safety.desired_force", "safety.barrier_active",
            "safety.fault", "safety.correction", "safety.guards")}
        cols["timestamp"] = np.asarray(table[rows]["timestamp"])
        m = episode_metrics(cols, {"seed": conds[k]["seed"], "success": conds[k]["success"]},
                            dt_s=1.0 / ds.meta.fps)
        recomputed.append(m)
        mine = doc["per_episode"][k]
        assert m.seed == mine["seed"] and m.success == mine["success"]
        assert m.completion_time_s == pytest.approx(mine["completion_time_s"], abs=1e-6)
        for arm in ("right", "left"):
            for name in ARM_METRICS:
                got, want = m.arms[arm].to_dict()[name], mine["arms"][arm][name]
                if want is None:
                    assert math.isnan(got), (arm, name)
                else:
                    assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (arm, name)
    agg = aggregate(recomputed)
    assert agg["success_rate"] == doc["success_rate"]
    for arm in ("right", "left"):
        assert agg["arms"][arm]["sclera_force_max_mN"]["max"] == pytest.approx(
            doc["arms"][arm]["sclera_force_max_mN"]["max"])
        assert agg["arms"][arm]["sclera_force_mean_mN"]["mean"] == pytest.approx(
            doc["arms"][arm]["sclera_force_mean_mN"]["mean"])
        assert agg["arms"][arm]["pct_time_sclera_over_120mN"]["mean"] == pytest.approx(
            doc["arms"][arm]["pct_time_sclera_over_120mN"]["mean"])


def test_seeded_results_do_not_depend_on_workers(run: tuple[Path, Path],
                                                 tmp_path: Path) -> None:
    rc = main(["eval", "--policy", "scripted", "--episodes", str(EPISODES), "--output",
               str(tmp_path), "--workers", "1", "--seed", "3", "--time-limit-s", TIME_LIMIT,
               "--safety", "paper", "--no-figures"])
    assert rc == 0
    a = json.loads((run[0] / "metrics.json").read_text())["per_episode"]
    b = json.loads((tmp_path / "metrics.json").read_text())["per_episode"]
    assert a == b


def test_random_policy_and_user_factory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rc = main(["eval", "--policy", "random", "--episodes", "1", "--output", str(tmp_path / "r"),
               "--workers", "1", "--time-limit-s", "0.5", "--no-figures"])
    assert rc == 0
    pkg = tmp_path / "mypolicies"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "still.py").write_text(
        "import numpy as np\n"
        "class Still:\n"
        "    resets = 0\n"
        "    def reset(self):\n"
        "        Still.resets += 1\n"
        "    def __call__(self, obs):\n"
        "        assert obs['observation.sclera_force'].shape == (4,)\n"
        "        return np.zeros(12, dtype=np.float32)\n"
        "def make():\n"
        "    return Still()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    rc = main(["eval", "--policy", "mypolicies.still:make", "--episodes", "1", "--output",
               str(tmp_path / "u"), "--workers", "1", "--time-limit-s", "0.5", "--no-figures"])
    assert rc == 0
    doc = json.loads((tmp_path / "u" / "metrics.json").read_text())
    assert doc["per_episode"][0]["pins_touched"] == 0
    assert sys.modules["mypolicies.still"].Still.resets >= 1


def test_render_writes_a_microscope_video(tmp_path: Path) -> None:
    pytest.importorskip("av")
    rc = main(["eval", "--policy", "scripted", "--episodes", "1", "--output", str(tmp_path),
               "--workers", "1", "--time-limit-s", "0.4", "--render", "--no-figures"])
    assert rc == 0
    import av

    video = tmp_path / "videos" / "episode_0000.mp4"
    with av.open(str(video)) as c:
        frames = list(c.decode(video=0))
    assert len(frames) == 10  # 40 ticks at 100 Hz, one frame in 4
    img = frames[0].to_ndarray(format="rgb24")
    assert img.std() > 1.0  # not a blank frame
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["per_episode"][0]["video"].endswith("episode_0000.mp4")


def test_operator_spec_drives_the_handles(tmp_path: Path) -> None:
    """operator:bmac:sitting: the simulated surgeon's hand wrench reaches the dataset features
    (before_step hook), so the cooperative handle force is measured."""
    pytest.importorskip("sherlearn.teleop.operators",
                        reason="the teleop engineer's operator models are not in this build")
    rc = main(["eval", "--policy", "operator:bmac:sitting", "--episodes", "1", "--output",
               str(tmp_path), "--workers", "1", "--time-limit-s", "0.5", "--no-figures",
               "--safety", "paper"])
    assert rc == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["arms"]["right"]["handle_force_mean_N"]["mean"] > 0.0
