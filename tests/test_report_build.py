"""``sherlearn report``: tables, Welch p-values against scipy, figures, datasets with and
without conditions, datasets with fewer features (as imported from real logs), Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from sherlearn.cli import main


@pytest.fixture(scope="module")
def evals(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    base = tmp_path_factory.mktemp("evals")
    outs = []
    for safety in ("barrier", "off"):
        out = base / safety
        assert main(["eval", "--policy", "random", "--episodes", "3", "--output", str(out),
                     "--workers", "2", "--time-limit-s", "0.6", "--safety", safety]) == 0
        outs.append(out)
    return outs


@pytest.fixture(scope="module")
def report(evals: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report")
    assert main(["report", *map(str, evals), "--output", str(out)]) == 0
    return out


def test_tables_and_welch_p_values_match_scipy(evals: list[Path], report: Path) -> None:
    md = (report / "report.md").read_text()
    for label in ("policy=random safety=barrier", "policy=random safety=off"):
        assert label in md
    assert "Welch" in md and "±" in md
    data = json.loads((report / "report.json").read_text())
    per = [json.loads((e / "metrics.json").read_text())["per_episode"] for e in evals]
    rows = [r for r in data["p_values"] if r["arm"] == "right"]
    assert len(rows) == 1
    for metric in ("sclera_force_mean_mN", "sclera_force_max_mN"):
        a = [e["arms"]["right"][metric] for e in per[0]]
        b = [e["arms"]["right"][metric] for e in per[1]]
        ref = sps.ttest_ind(a, b, equal_var=False).pvalue
        assert rows[0][metric] == pytest.approx(ref, rel=1e-9)
    cond = data["conditions"]["policy=random safety=barrier"]
    mean, sd, n = cond["arms"]["left"]["sclera_force_max_mN"]
    vals = [e["arms"]["left"]["sclera_force_max_mN"] for e in per[0]]
    assert n == 3 and mean == pytest.approx(np.mean(vals)) and sd == pytest.approx(
        np.std(vals, ddof=1))


def test_figures_written_and_linked(report: Path) -> None:
    figs = sorted(p.name for p in (report / "figures").glob("*.png"))
    assert "bars.png" in figs and "per_trial.png" in figs and sum(f.startswith("force_trace_") for f in figs) == 2
    md = (report / "report.md").read_text()
    for f in figs:
        assert f"figures/{f}" in md
    html = (report / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figs)


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    return None


def test_html_renders_in_headless_chromium(report: Path) -> None:
    exe = _chromium()
    if exe is None:
        pytest.skip("chromium is not installed (apt-get install -y chromium)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    url = (report / "report.html").resolve().as_uri()
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run([exe, *flags, f"--user-data-dir={profile}", "--dump-dom", url],
                             capture_output=True, text=True, timeout=90).stdout
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert m, dom[:500]
    assert m.group(1) == m.group(2) and int(m.group(2)) >= 4  # every figure decoded
    assert int(re.search(r'data-tables="(\d+)"', dom).group(1)) >= 4
    with tempfile.TemporaryDirectory() as profile:
        shot = Path(profile) / "shot.png"
        subprocess.run([exe, *flags, f"--user-data-dir={profile}", f"--screenshot={shot}",
                        "--window-size=1280,2000", url], capture_output=True, timeout=90)
        assert shot.stat().st_size > 20_000
        import matplotlib.image as mpimg

        img = mpimg.imread(shot)
    assert img.shape[0] == 2000 and img[..., :3].std() > 0.05  # not a blank page


def _synthetic_frames(n: int, peak_n: float, rng: np.random.Generator) -> dict[str, np.ndarray]:
    from sherlearn.features import FEATURES

    frames = {f.key: np.zeros((n, f.dim), np.float32) for f in FEATURES}
    t = np.linspace(0, 1, n)
    frames["observation.sclera_force"][:, 0] = peak_n * np.sin(np.pi * t)
    frames["observation.sclera_force"][:, 2] = 0.5 * peak_n * np.sin(np.pi * t)
    frames["observation.sclera_force"] += rng.normal(0, 0.002, (n, 4)).astype(np.float32)
    return frames


def test_dataset_grouped_by_recorded_conditions(tmp_path: Path) -> None:
    from sherlearn.record import EpisodeWriter

    rng = np.random.default_rng(0)
    w = EpisodeWriter.create(tmp_path / "ds", fps=100, checkpoint_every=8)
    for k in range(6):
        posture = "sitting" if k % 2 == 0 else "standing"
        peak = 0.10 if posture == "sitting" else 0.15
        fr = _synthetic_frames(60, peak + 0.01 * k, rng)
        for t in range(60):
            w.add_frame({key: v[t] for key, v in fr.items()}, "task")
        w.save_episode({"mode": "BMAT", "posture": posture, "day": 1, "trial": k,
                        "success": True})
    w.finalize()
    out = tmp_path / "rep"
    assert main(["report", str(tmp_path / "ds"), "--output", str(out)]) == 0
    data = json.loads((out / "report.json").read_text())
    assert list(data["conditions"]) == ["sitting BMAT", "standing BMAT"]
    st = data["conditions"]["standing BMAT"]
    assert st["n"] == 3 and st["success_rate"] == 1.0
    assert st["arms"]["right"]["sclera_force_max_mN"][0] > 150
    assert st["arms"]["right"]["pct_time_sclera_over_120mN"][0] > 10
    [row] = [r for r in data["p_values"] if r["arm"] == "right"]
    assert (row["a"], row["b"]) == ("standing BMAT", "sitting BMAT")  # the paper's pair
    assert row["sclera_force_max_mN"] < 0.05
    md = (out / "report.md").read_text()
    assert "Beside the paper" in md and "290.49 ± 38.89" in md


def test_a_report_counted_against_another_limit_says_so(tmp_path: Path) -> None:
    from sherlearn.errors import DatasetError
    from sherlearn.metrics import Limits
    from sherlearn.record import EpisodeWriter
    from sherlearn.report import build_report, report_from_paths
    from sherlearn.report.sources import load_inputs

    rng = np.random.default_rng(2)
    w = EpisodeWriter.create(tmp_path / "ds", fps=100, checkpoint_every=8)
    for k in range(2):
        fr = _synthetic_frames(60, 0.15, rng)
        for t in range(60):
            w.add_frame({key: v[t] for key, v in fr.items()}, "task")
        w.save_episode({"mode": "BMAT", "posture": "standing", "trial": k, "success": True})
    w.finalize()
    lim = Limits(sclera_limit_n=0.140, afc_threshold_n=0.090)
    out = tmp_path / "rep"
    files = report_from_paths([tmp_path / "ds"], out, limits=lim)
    data = json.loads(files.data.read_text())
    assert data["limits"] == pytest.approx({"sclera_limit_mN": 140.0, "afc_threshold_mN": 90.0})
    arms = data["conditions"]["standing BMAT"]["arms"]["right"]
    assert "pct_time_sclera_over_140mN" in arms and "pct_time_sclera_over_90mN" in arms
    assert "pct_time_sclera_over_120mN" not in arms
    md = files.markdown.read_text()
    assert "% time > 140 mN" in md and "over 140 mN" in md and "120 mN" not in md
    # the paper's time over 120 mN has no counterpart over 140 mN
    assert all(r["metric"] != "pct_time_sclera_over_120mN" for r in data["paper_comparison"])
    mixed = load_inputs([tmp_path / "ds"], lim) + load_inputs([tmp_path / "ds"])
    with pytest.raises(DatasetError, match="different limits"):
        build_report(mixed, tmp_path / "rep2")


def test_dataset_with_fewer_features_like_an_imported_log(tmp_path: Path) -> None:
    """A real-log import may hold only some features, at its own rate: no error, n/a cells."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    feats = {"observation.sclera_force": {"dtype": "float32", "shape": (4,),
                                          "names": ["right_Fx", "right_Fy", "left_Fx", "left_Fy"]},
             "observation.tip_force": {"dtype": "float32", "shape": (6,), "names": None}}
    ds = LeRobotDataset.create(repo_id="local/real", fps=200, root=tmp_path / "real",
                               features=feats, use_videos=False)
    rng = np.random.default_rng(1)
    for _ in range(2):
        for t in range(400):
            f = np.array([0.13 if 100 <= t < 120 else 0.05, 0.0, np.nan, np.nan], np.float32)
            ds.add_frame({"observation.sclera_force": f + rng.normal(0, 1e-4, 4).astype(np.float32),
                          "observation.tip_force": np.zeros(6, np.float32), "task": "real"})
        ds.save_episode()
    ds.finalize()
    out = tmp_path / "rep"
    assert main(["report", str(tmp_path / "real"), "--output", str(out)]) == 0
    data = json.loads((out / "report.json").read_text())
    [(label, cond)] = data["conditions"].items()
    assert label == "dataset=real" and cond["n"] == 2
    mean, _, n = cond["arms"]["right"]["pct_time_sclera_over_120mN"]
    assert n == 2 and mean == pytest.approx(5.0)
    assert cond["episode"]["completion_time_s"][0] == pytest.approx(2.0)  # 400 frames at 200 Hz
    assert cond["arms"]["left"]["sclera_force_mean_mN"][2] == 0  # left arm absent: n/a
    assert cond["arms"]["right"]["afc_activations"][2] == 0
    assert "n/a" in (out / "report.md").read_text()


def test_report_on_a_real_sher_log_import(tmp_path: Path, shared_data: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from sherlearn.cli import build_parser

    if "import" not in build_parser()._subparsers._group_actions[0].choices:  # type: ignore
        pytest.skip("`sherlearn import` (the importer) is not in this build")
    logs = sorted((shared_data / "sher_robot_logs").glob("*.csv"))[:1]
    if not logs:
        pytest.skip("no real SHER robot logs")
    root = tmp_path / "imported"
    assert main(["import", *map(str, logs), "--root", str(root)]) == 0
    out = tmp_path / "rep"
    assert main(["report", str(root), "--output", str(out)]) == 0
    data = json.loads((out / "report.json").read_text())
    n = sum(c["n"] for c in data["conditions"].values())
    assert n == len(logs)
    for cond in data["conditions"].values():
        mean, _, k = cond["arms"]["right"]["sclera_force_max_mN"]
        assert k > 0 and 1.0 < mean < 2000.0  # real peaks are tens to hundreds of mN
