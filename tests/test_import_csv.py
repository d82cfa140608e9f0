"""`sherlearn import` of the real SHER robot logs and of other CSV layouts.

The force figures are checked against values computed here straight from the CSV files with the
csv module, independently of the importer.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sherlearn.cli import main
from sherlearn.errors import ConfigError, DatasetError
from sherlearn.features import lerobot_features
from sherlearn.importers import ColumnMap, import_paths, read_csv, sher_robot_log_map
from sherlearn.importers.csv_log import SHER_ROBOT_LOG

LIMIT_MN = 120.0
SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def logs_dir(shared: Path) -> Path:
    d = shared / "sher_robot_logs"
    if not d.is_dir():
        pytest.skip(f"no SHER robot logs at {d}")
    return d


def csv_figures(path: Path) -> tuple[float, float, float, int]:
    """max, mean, % of samples over 120 mN of ScleraForceNorm_mN, and the row count."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = [h.strip() for h in rows[0]]
    header[0] = header[0].removeprefix("# ")
    k = header.index("ScleraForceNorm_mN")
    vals = [float(r[k]) for r in rows[1:] if r]
    over = sum(1 for v in vals if v > LIMIT_MN)
    return max(vals), sum(vals) / len(vals), 100.0 * over / len(vals), len(vals)


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    logs = logs_dir(SHARED_DATA)
    root = tmp_path_factory.mktemp("imp") / "real"
    assert main(["import", str(logs), "--root", str(root)]) == 0
    return logs, root


def test_nine_logs_are_nine_episodes_that_lerobot_loads(imported: tuple[Path, Path]) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sherlearn.record.dataset import read_conditions

    logs, root = imported
    ds = LeRobotDataset("sherlearn/imported", root=root)
    files = sorted(p.name for p in logs.glob("*.csv"))
    assert len(files) == 9
    assert ds.meta.total_episodes == 9
    feats = {k: v for k, v in ds.meta.features.items() if k in lerobot_features()}
    assert set(feats) == set(lerobot_features())
    conds = read_conditions(root)
    assert sorted(c["file"] for c in conds.values()) == files
    assert all(c["arms"] == ["right"] and c["source"] == "sher_robot_log" for c in conds.values())
    assert ds.meta.fps == 198  # ~197.5 Hz rows, one per frame


def test_sclera_force_figures_match_the_csv_files(imported: tuple[Path, Path]) -> None:
    from sherlearn.record.dataset import load_dataset, read_conditions

    logs, root = imported
    ds = load_dataset(root)
    conds = read_conditions(root)
    table = ds.hf_dataset.with_format("numpy")
    sclera = np.asarray(table["observation.sclera_force"], dtype=float)
    ep_index = np.asarray(table["episode_index"])
    for ep, cond in conds.items():
        f_max, f_mean, pct, n = csv_figures(logs / cond["file"])
        f = sclera[ep_index == ep]
        assert len(f) == n
        norm = np.hypot(f[:, 0], f[:, 1]) * 1e3  # right arm, mN
        assert norm.max() == pytest.approx(f_max, rel=1e-5)
        assert norm.mean() == pytest.approx(f_mean, rel=1e-5)
        assert 100.0 * np.mean(norm > LIMIT_MN) == pytest.approx(pct, abs=100.0 / n)
        assert np.all(np.isnan(f[:, 2:]))  # no left arm in these logs
    print(f"checked {len(conds)} episodes against the CSV files")


def test_positions_are_mm_and_radians(imported: tuple[Path, Path]) -> None:
    logs, _ = imported
    ep = read_csv(sorted(logs.glob("*.csv"))[0], sher_robot_log_map())
    state = ep.frames["observation.state"]
    assert np.nanmax(np.abs(state[:, :3])) < 0.06  # stages within +-60 mm, in m
    span = np.nanmax(state[:, 3:5], axis=0) - np.nanmin(state[:, 3:5], axis=0)
    assert np.all((span > math.radians(3)) & (span < math.radians(45)))


def _head(src: Path, dst: Path, lines: int) -> list[str]:
    text = src.read_text().splitlines(keepends=True)[:lines]
    dst.write_text("".join(text))
    return text


def test_malformed_value_names_the_file_and_line(tmp_path: Path, shared_data: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    src = sorted(logs_dir(shared_data).glob("*.csv"))[0]
    bad = tmp_path / "bad.csv"
    lines = _head(src, bad, 40)
    fields = lines[19].split(",")
    fields[8] = "12.3x"  # ScleraForceNorm_mN on line 20
    lines[19] = ",".join(fields)
    bad.write_text("".join(lines))
    root = tmp_path / "ds"
    assert main(["import", str(bad), "--root", str(root)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"{bad}:20" in err and "ScleraForceNorm_mN" in err and "12.3x" in err
    assert not root.exists()  # nothing written


def test_truncated_file_names_the_file_and_line(tmp_path: Path, shared_data: Path) -> None:
    src = sorted(logs_dir(shared_data).glob("*.csv"))[0]
    cut = tmp_path / "cut.csv"
    text = "".join(src.read_text().splitlines(keepends=True)[:31])
    cut.write_text(text[: len(text) - 200])  # the last line loses its tail
    with pytest.raises(DatasetError, match=rf"{cut}:31: expected 49 fields .* truncated"):
        import_paths([cut], tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_unknown_csv_layout_asks_for_a_column_map(tmp_path: Path) -> None:
    f = tmp_path / "other.csv"
    f.write_text("t,Fs\n0,1\n")
    with pytest.raises(DatasetError, match="--column-map"):
        import_paths([f], tmp_path / "ds")


def test_other_layout_through_a_column_map(tmp_path: Path) -> None:
    data = tmp_path / "session.csv"
    rows = ["time_ms;fx_mN;fy_mN;x_mm"] + [f"{10 * i};{i};{-2 * i};{0.5 * i}" for i in range(50)]
    data.write_text("\n".join(rows) + "\n")
    cmap = tmp_path / "map.yaml"
    cmap.write_text(yaml.safe_dump({
        "delimiter": ";", "time": {"column": "time_ms", "scale": 0.001}, "task": "pegs",
        "arms": ["left"],
        "features": {"observation.sclera_force": {"left_Fx": {"column": "fx_mN", "scale": 1e-3},
                                                  "left_Fy": {"column": "fy_mN", "scale": 1e-3}},
                     "observation.state": {"left_x": {"column": "x_mm", "scale": 1e-3}}},
    }))
    root = tmp_path / "ds"
    assert main(["import", str(data), "--root", str(root), "--column-map", str(cmap)]) == 0
    from sherlearn.record.dataset import load_dataset, read_conditions

    ds = load_dataset(root)
    assert ds.meta.fps == 100 and ds.meta.total_frames == 50
    f = np.asarray(ds.hf_dataset.with_format("numpy")["observation.sclera_force"])
    np.testing.assert_allclose(f[:, 2], np.arange(50) * 1e-3, rtol=1e-6)
    np.testing.assert_allclose(f[:, 3], -2 * np.arange(50) * 1e-3, rtol=1e-6)
    assert np.all(np.isnan(f[:, :2]))
    assert read_conditions(root)[0]["arms"] == ["left"]


def test_column_map_errors_list_the_valid_names() -> None:
    with pytest.raises(ConfigError, match="right_Fx, right_Fy"):
        ColumnMap.from_dict({"features": {"observation.sclera_force": {"Fx": "a"}}})
    with pytest.raises(ConfigError, match="unknown feature"):
        ColumnMap.from_dict({"features": {"observation.nope": {"x": "a"}}})
    with pytest.raises(ConfigError, match="unknown keys"):
        ColumnMap.from_dict({"features": {}, "delimeter": ";"})


def test_printed_column_map_is_the_builtin_one(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["import", "--print-column-map"]) == 0
    raw = yaml.safe_load(capsys.readouterr().out)
    assert raw == yaml.safe_load(yaml.safe_dump(SHER_ROBOT_LOG))
    ColumnMap.from_dict(raw)
