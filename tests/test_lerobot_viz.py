"""lerobot's dataset viewer and sclera forces: lerobot-dataset-viz alone logs only
observation.state and action, so the sclera force is in the state (features.STATE_FORCE_NAMES) and
reaches it there, by name; `sherlearn view` runs lerobot's viewer and adds |F_s| per arm in mN
with the 100 / 120 mN lines and the safety features to the same rerun recording (.rrd read back
with rerun's own reader)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
pytest.importorskip("rerun", reason="pip install 'lerobot[viz]==0.6.1' (rerun-sdk)")

from sherlearn import cli  # noqa: E402
from sherlearn.features import STATE_FORCE_SLICE  # noqa: E402
from sherlearn.record import load_dataset  # noqa: E402
from sherlearn.record.session import Controls, RecordConfig, record_session  # noqa: E402
from sherlearn.record.view import read_rrd_series, read_rrd_views  # noqa: E402
from sherlearn.teleop.scripted import ScriptedSurgeon  # noqa: E402

EPISODE = 1


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("viz") / "demos"
    record_session(RecordConfig(root=root, episodes=2, episode_time_s=0.3, fps=50, seed=3,
                                progress=False, log=False), ScriptedSurgeon(),
                   controls=Controls(keyboard=False))
    return root


def _columns(root: Path, episode: int) -> dict[str, np.ndarray]:
    ds = load_dataset(root).hf_dataset.with_format("numpy")
    rows = np.flatnonzero(np.asarray(ds["episode_index"]) == episode)
    order = np.argsort(np.asarray(ds["frame_index"])[rows])
    return {k: np.stack(ds[k])[rows][order] for k in ("observation.sclera_force",
                                                      "safety.barrier_active", "safety.fault",
                                                      "observation.state")}


def test_lerobots_viewer_alone_logs_state_and_action_only(
        dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What lerobot-dataset-viz (lerobot's own CLI, its main() in this process) saves for a
    sherlearn dataset."""
    import rerun as rr
    from lerobot.scripts import lerobot_dataset_viz

    monkeypatch.setattr(sys, "argv", [
        "lerobot-dataset-viz", "--repo-id", "sherlearn/demos", "--root", str(dataset),
        "--episode-index", str(EPISODE), "--save", "1", "--output-dir", str(tmp_path),
        "--num-workers", "0"])
    lerobot_dataset_viz.main()
    rr.disconnect()  # the .rrd is complete once the file sink is closed
    (rrd,) = tmp_path.glob("*.rrd")
    got = read_rrd_series(rrd)
    assert set(got) == {"state", "action"}
    cols = _columns(dataset, EPISODE)
    np.testing.assert_allclose(got["state"]["values"], cols["observation.state"], rtol=1e-6)
    # the sclera force reaches lerobot's own viewer inside the state, under its names
    forces = got["state"]["values"][:, STATE_FORCE_SLICE]
    np.testing.assert_array_equal(forces, cols["observation.sclera_force"].astype(float))
    assert np.abs(forces).max() > 1e-4  # a real load, not zeros
    names = lerobot_dataset_viz.get_feature_names(load_dataset(dataset), "observation.state")
    assert names[STATE_FORCE_SLICE] == ["right_Fx", "right_Fy", "left_Fx", "left_Fy"]


def test_sherlearn_view_adds_forces_and_safety_to_lerobots_views(dataset: Path,
                                                                 tmp_path: Path) -> None:
    assert cli.main(["view", "--root", str(dataset), "--episode", str(EPISODE),
                     "--save", str(tmp_path)]) == 0
    (rrd,) = tmp_path.glob("*.rrd")
    got = read_rrd_series(rrd)
    cols = _columns(dataset, EPISODE)
    n = len(cols["observation.sclera_force"])
    assert n == 15
    for ent in ("state", "action"):  # lerobot's own logging, unchanged
        assert got[ent]["values"].shape[0] == n
    np.testing.assert_allclose(got["state"]["values"], cols["observation.state"], rtol=1e-6)
    mn = cols["observation.sclera_force"].astype(float) * 1e3
    for i, arm in enumerate(("right", "left")):
        s = got[f"sclera_force_mN/{arm}"]
        np.testing.assert_array_equal(s["frame_index"], np.arange(n))  # lerobot's timeline
        np.testing.assert_allclose(s["values"][:, 0], np.hypot(mn[:, 2 * i], mn[:, 2 * i + 1]),
                                   rtol=1e-9)
    np.testing.assert_array_equal(got["sclera_force_mN/threshold"]["values"], 100.0)
    np.testing.assert_array_equal(got["sclera_force_mN/limit"]["values"], 120.0)
    np.testing.assert_allclose(got["observation.sclera_force"]["values"],
                               cols["observation.sclera_force"], rtol=1e-7)
    for key in ("safety.barrier_active", "safety.fault"):
        np.testing.assert_array_equal(got[key]["values"], cols[key])
    views = read_rrd_views(rrd)
    assert views["sclera force |F_s| [mN]"] == "sclera_force_mN"
    assert {"state", "action", "safety.barrier_active", "observation.tip_force"} <= set(views)
