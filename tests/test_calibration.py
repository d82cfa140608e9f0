"""Calibration (issue 15): the statistics on synthetic signals compute what they should; on the
real logs (``../shared/data``, skipped where absent) they reproduce the documented figures; the
real-log operator follows the logs' protocol; ``sherlearn calibrate`` runs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sherlearn.calibration import reallog
from sherlearn.calibration.compare import bars, compare, real_summaries, table_text
from sherlearn.calibration.stats import (
    Trace,
    force_depth_r,
    in_eye_mean,
    lowpass,
    summarize,
    trial_stats,
)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_data = pytest.mark.skipif(not (DATA / reallog.ROBOT_LOGS).is_dir(),
                                reason="real SHER logs not in ../shared/data")
FS = 200.0


def _trace(f: np.ndarray, depth: np.ndarray | None = None) -> Trace:
    return Trace(np.arange(len(f)) / FS, f, depth)


# ---------------------------------------------------------------- synthetic signals
def test_plateau_mean_fraction_and_max() -> None:
    f = np.zeros(int(30 * FS))
    f[int(10 * FS):int(20 * FS)] = 0.100  # 10 s at 100 mN in 30 s
    s = trial_stats(_trace(f))
    assert s["max_mN"] == pytest.approx(100.0)
    assert s["in_eye_mean_mN"] == pytest.approx(100.0, abs=2.0)  # the filtered edges
    assert s["pct_over_120mN"] == 0.0
    assert s["in_eye_frac"] == pytest.approx(1 / 3, abs=0.01)
    g = f.copy()
    g[int(15 * FS):int(20 * FS)] = 0.150  # half of the in-eye time over 120 mN
    assert trial_stats(_trace(g))["pct_over_120mN"] == pytest.approx(50.0, abs=1.5)


def test_sine_rate_p95_and_max() -> None:
    t = np.arange(int(20 * FS)) / FS
    amp, hz = 0.040, 1.0
    f = 0.100 + amp * np.sin(2 * np.pi * hz * t)  # always in the eye, well under 5 Hz
    s = trial_stats(Trace(t, f))
    peak = amp * 2 * np.pi * hz * 1e3  # mN/s
    assert s["dfdt_max_mNps"] == pytest.approx(peak, rel=0.01)
    assert s["dfdt_p95_mNps"] == pytest.approx(peak * math.sin(0.95 * math.pi / 2), rel=0.01)


def test_lowpass_removes_noise_above_5hz() -> None:
    t = np.arange(int(10 * FS)) / FS
    f = 0.05 + 0.01 * np.sin(2 * np.pi * 40 * t)
    assert np.ptp(lowpass(t, f)[200:-200]) < 1e-4


def test_force_depth_r_and_none_without_depth() -> None:
    depth = np.linspace(0.002, 0.025, 4000)
    f = 5.0 * depth  # 10-125 mN, linear in depth
    assert force_depth_r(_trace(f, depth)) == pytest.approx(1.0, abs=1e-3)
    assert math.isnan(force_depth_r(_trace(f)))
    assert math.isnan(in_eye_mean(_trace(np.zeros(400))))


def test_summaries_and_bars() -> None:
    s = summarize([1.0, 3.0, math.nan])
    assert (s.mean, s.n, s.lo, s.hi) == (2.0, 2, 1.0, 3.0)
    assert s.sd == pytest.approx(math.sqrt(2))
    real = real_summaries([], None)  # documented figures
    assert real["max_mN"].mean == 310.0
    lo, hi, _ = bars(real)["dfdt_p95_mNps"]
    assert (lo, hi) == (177.0, 708.0)


# ---------------------------------------------------------------- the real logs
@needs_data
def test_real_logs_reproduce_the_documented_figures() -> None:
    logs = reallog.read_robot_logs(DATA)
    assert len(logs) == 9
    per = [trial_stats(t) for t in logs]
    mx = summarize([p["max_mN"] for p in per])
    assert (round(mx.mean), round(mx.sd), round(mx.lo), round(mx.hi)) == (310, 43, 217, 352)
    assert summarize([p["in_eye_mean_mN"] for p in per]).mean == pytest.approx(91, abs=2)
    assert summarize([p["pct_over_120mN"] for p in per]).mean == pytest.approx(24, abs=1.5)
    assert summarize([p["dfdt_p95_mNps"] for p in per]).mean == pytest.approx(354, abs=10)
    top = summarize([p["dfdt_max_mNps"] for p in per])
    assert 1000 <= top.lo and top.hi <= 2100
    assert summarize([p["in_eye_frac"] for p in per]).mean == pytest.approx(0.5, abs=0.05)


@needs_data
def test_force_log_depth_relation() -> None:
    fl = reallog.read_force_log(DATA)
    assert fl is not None
    assert trial_stats(fl)["force_depth_r"] == pytest.approx(0.71, abs=0.01)
    bins = {(b["lo_mm"], b["hi_mm"]): b["force_mN"] for b in reallog.depth_bins(fl)}
    assert bins[(4.0, 8.0)] < 20
    assert 115 < bins[(20.0, 24.0)] < 130 and 135 < bins[(24.0, 28.0)] < 150


# ---------------------------------------------------------------- the real-log condition
def test_operator_follows_the_protocol() -> None:
    from sherlearn.calibration.sim import run_trials

    (tr,) = run_trials(1, seed=0, plant="v0")
    assert tr.depth_m is not None
    t, d, f = tr.time_s, tr.depth_m, tr.force_n
    assert 15.0 <= t[-1] <= 21.0
    deep = float(d.max())
    assert 0.015 < deep < 0.021 and d[-1] < 0.006  # in to ~18 mm and back out
    assert f[t < 1.0].max() < 0.005  # still at the start: no load
    k_deep = int(np.argmax(d > deep - 0.001))
    assert float(f[k_deep]) > 3 * float(np.median(f[(d < 0.008) & (t > 2.0)]))
    rows = compare(real_summaries([], None), [tr])
    assert "per-trial max" in table_text(rows)


def test_reallog_agent_is_registered() -> None:
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.errors import ConfigError

    cfg = parse_agent("reallog:2")
    assert cfg.spec() == "reallog:2" and parse_agent(cfg.spec()) == cfg
    op = make_agent(cfg, seed=4)
    assert 15.0 <= op.duration_s <= 21.0
    with pytest.raises(ConfigError):
        parse_agent("reallog:x")


def test_fit_moves_the_amplitudes_towards_the_logs() -> None:
    from dataclasses import replace

    from sherlearn.calibration.fit import FITTED, fit_profile, parse_overrides
    from sherlearn.errors import ConfigError
    from sherlearn.teleop.operators.single_hand import SingleHandProfile

    assert parse_overrides(["sweep_m=0.001", "pedal=0.6"]) == {"sweep_m": 0.001, "pedal": 0.6}
    for bad in ("sweep_m", "nope=1", "sweep_m=x", "insert_s=1"):
        with pytest.raises(ConfigError):
            parse_overrides([bad])
    weak = replace(SingleHandProfile(), sweep_m=0.3e-3, misalign_rad=0.04)
    real = real_summaries([], None)
    fitted, history = fit_profile(real, weak, trials=1, plant="v0", rounds=2)
    assert len(history) == 2 and set(history[0]["params"]) == set(FITTED)
    assert fitted.sweep_m > weak.sweep_m and fitted.misalign_rad > weak.misalign_rad


# ---------------------------------------------------------------- the command
def test_calibrate_help_and_two_trials(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from sherlearn.cli import main

    assert main(["calibrate", "--help"]) == 0
    assert "--paper-trials" in capsys.readouterr().out
    rc = main(["calibrate", "--trials", "2", "--skip-paper", "--plant", "v0",
               "--set", "pedal=0.75", "--output", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "per-trial max" in out and ("PASS" in out or "FAIL" in out)
    doc = json.loads((tmp_path / "calibration.json").read_text())
    assert doc["trials"] == 2 and len(doc["real_log_condition"]) == 8
    assert doc["operator"]["pedal"] == 0.75 and doc["fit"] == []
    assert (tmp_path / "calibration.png").stat().st_size > 10_000
