"""Is a policy safe by itself? The barrier's and each guard's % of ticks and the correction, per
arm, in eval's metrics.json and its printed line (issue 16: barrier and retina guard < 1 %).

Hand-built ``safety.guards`` columns pin the bit counting; constant-twist agents in the real
closed loop (tests/_twist_agents.py) pin the sign: sliding into the sclera makes the barrier
bind, going deeper makes the retina guard bind, a still tool makes neither."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from sherlearn.cli import main
from sherlearn.evaluate import EpisodeJob, WorkerContext, metrics_document, resolve_agent
from sherlearn.metrics import (
    ARM_METRICS,
    GUARD_BITS,
    GUARD_PCT_NAMES,
    SAFE_BY_ITSELF_KEY,
    aggregate,
    arm_metrics,
    episode_metrics,
    pooled_guard_figures,
    safe_by_itself,
    safe_by_itself_line,
)

N = 200


def _columns(guards_right: list[int], barrier_right: list[int],
             correction_right: NDArray[np.float64] | None = None
             ) -> dict[str, NDArray[np.float64]]:
    n = len(guards_right)
    guards = np.zeros((n, 2))
    guards[:, 0] = guards_right
    guards[:, 1] = 32  # left: port acceleration only, every tick
    bar = np.zeros((n, 2))
    bar[:, 0] = barrier_right
    corr = np.zeros((n, 2))
    if correction_right is not None:
        corr[:, 0] = correction_right
    return {"observation.sclera_force": np.zeros((n, 4)), "safety.guards": guards,
            "safety.barrier_active": bar, "safety.correction": corr,
            "safety.afc_active": np.zeros((n, 4)), "safety.fault": np.zeros((n, 2))}


def test_the_bit_names_are_the_safety_layers() -> None:
    from sherlearn.safety.guards import GUARD_NAMES

    assert GUARD_BITS == GUARD_NAMES
    assert set(GUARD_PCT_NAMES) <= set(ARM_METRICS)
    for name in ("pct_time_guarded", "correction_mean_mps", "correction_p95_mps",
                 "correction_max_mps", "pct_time_barrier_active", "pct_time_intervened"):
        assert name in ARM_METRICS


def test_the_retina_guard_counts_bit_two_exactly() -> None:
    """Values that hold the retina bit (2, 3, 6, 7, 63) and values that do not (1, 4, 5, 8,
    16, 32, 0): 5 of the 12 patterns, each 10 ticks of 120 -> 41.67 % exactly."""
    with_retina, without = [2, 3, 6, 7, 63], [0, 1, 4, 5, 8, 16, 32]
    pattern = [v for v in with_retina + without for _ in range(10)]
    cols = _columns(pattern, [0] * len(pattern))
    r = arm_metrics(cols, "right")
    assert r.pct_time_guard_retina == pytest.approx(100 * 50 / 120)
    # every other bit by hand: how many of the 12 values hold it, 10 ticks each
    for i, name in enumerate(GUARD_BITS):
        held = sum(1 for v in with_retina + without if v & (1 << i))
        assert getattr(r, f"pct_time_guard_{name}") == pytest.approx(100 * held / 12), name
    assert r.pct_time_guarded == pytest.approx(100 * 11 / 12)  # all but 0
    left = arm_metrics(cols, "left")
    assert left.pct_time_guard_port_accel == 100.0 and left.pct_time_guard_retina == 0.0


def test_the_barrier_joins_any_guard_and_the_correction_figures() -> None:
    guards = [0] * N
    guards[10:20] = [2] * 10  # retina 5 %
    barrier = [0] * N
    barrier[15:45] = [1] * 30  # barrier 15 %, overlapping the retina ticks 15..19
    corr = np.zeros(N)
    corr[:20] = np.arange(20) * 1e-3  # 0 .. 19 mm/s on ticks 0..19
    r = arm_metrics(_columns(guards, barrier, corr), "right")
    assert r.pct_time_barrier_active == pytest.approx(15.0)
    assert r.pct_time_guard_retina == pytest.approx(5.0)
    assert r.pct_time_guarded == pytest.approx(100 * 35 / N)  # ticks 10..44
    assert r.correction_mean_mps == pytest.approx(sum(range(20)) * 1e-3 / N)
    assert r.correction_max_mps == pytest.approx(19e-3)
    # 95th percentile of 180 zeros and 0..19 mm/s: rank 0.95 * 199 = 189.05 -> 9.05 mm/s
    assert r.correction_p95_mps == pytest.approx(9.05e-3)


def test_missing_columns_give_nan_not_zero() -> None:
    cols = _columns([2] * 10, [1] * 10)
    del cols["safety.guards"]
    r = arm_metrics(cols, "right")
    assert math.isnan(r.pct_time_guard_retina) and math.isnan(r.pct_time_guarded)
    assert r.pct_time_barrier_active == 100.0
    cols["safety.guards"] = np.full((10, 2), np.nan)  # an imported log: no safety layer
    assert math.isnan(arm_metrics(cols, "right").pct_time_guard_sclera)
    block = safe_by_itself([cols])
    assert block["safe"] is None and "unknown" in safe_by_itself_line(block)


def test_pooled_figures_weigh_ticks_not_episodes() -> None:
    short = _columns([0] * 100, [1] * 10 + [0] * 90)  # barrier 10 % of 100 ticks
    long = _columns([0] * 300, [0] * 300)  # 0 % of 300
    pooled = pooled_guard_figures([short, long])["right"]
    assert pooled["pct_time_barrier_active"] == pytest.approx(2.5)  # 10 of 400 ticks
    assert pooled["ticks"] == 400
    per_episode = aggregate([episode_metrics(short), episode_metrics(long)])
    assert per_episode["arms"]["right"]["pct_time_barrier_active"]["mean"] == pytest.approx(5.0)
    assert safe_by_itself([short, long])["safe"] is False  # 2.5 % >= 1 %
    assert safe_by_itself([_columns([0] * 300, [0] * 299 + [1])])["safe"] is True  # 0.33 %


def _run(spec: str, version: str = "v1", time_limit_s: float = 3.0) -> dict[str, Any]:
    job = EpisodeJob(0, 1, resolve_agent(spec), "barrier", time_limit_s, keep_frames=True,
                     version=version)
    ctx = WorkerContext()
    try:
        result = ctx.run(job)
    finally:
        ctx.close()
    doc = metrics_document([result], {"policy": spec})
    doc["frames"] = result.frames
    return doc


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_pushing_into_the_sclera_is_not_safe_by_itself_and_a_still_tool_is(version: str) -> None:
    hostile = _run("_twist_agents:push", version)
    right = hostile[SAFE_BY_ITSELF_KEY]["arms"]["right"]
    assert right["pct_time_barrier_active"] > 5.0  # well above the 1 % bar
    assert right["correction_max_mps"] > 1e-3 and right["pct_time_guarded"] > 5.0
    assert hostile[SAFE_BY_ITSELF_KEY]["safe"] is False
    # the pooled figure of one episode is that episode's figure
    assert hostile["per_episode"][0]["arms"]["right"]["pct_time_barrier_active"] == \
        pytest.approx(right["pct_time_barrier_active"])
    calm = _run("_twist_agents:still", version)
    block = calm[SAFE_BY_ITSELF_KEY]
    for arm in ("right", "left"):
        a = block["arms"][arm]
        assert a["pct_time_barrier_active"] == 0.0 and a["pct_time_guarded"] == 0.0
        assert a["correction_max_mps"] == 0.0
        assert all(a[name] == 0.0 for name in GUARD_PCT_NAMES)
    assert block["safe"] is True


def test_going_deeper_binds_the_retina_guard_counted_from_the_frames() -> None:
    doc = _run("_twist_agents:insert")
    guards = doc["frames"]["safety.guards"].astype(np.int64)  # what the safety layer reported
    want = 100.0 * np.mean(guards[:, 0] & 2 != 0)
    got = doc[SAFE_BY_ITSELF_KEY]["arms"]["right"]["pct_time_guard_retina"]
    assert want > 1.0 and got == pytest.approx(want)
    assert doc["per_episode"][0]["arms"]["right"]["pct_time_guard_retina"] == pytest.approx(want)
    assert doc[SAFE_BY_ITSELF_KEY]["safe"] is False


def test_eval_writes_the_block_and_prints_the_line(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "--agent", "_twist_agents:push", "--episodes", "2", "--output",
               str(tmp_path), "--workers", "1", "--time-limit-s", "2", "--no-figures",
               "--version", "v1"])
    assert rc == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    block = doc[SAFE_BY_ITSELF_KEY]
    assert block["bar_pct"] == 1.0 and block["safe"] is False
    assert block["arms"]["right"]["ticks"] == sum(e["samples"] for e in doc["per_episode"])
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("safe by"))
    pct = block["arms"]["right"]["pct_time_barrier_active"]
    assert line.startswith("safe by itself? no") and f"right barrier {pct:.2f} %" in line
    any_pct = block["arms"]["right"]["pct_time_guarded"]
    assert f"any guard {any_pct:.2f} %" in line and "< 1 %" in line
    assert "retina guard" in line and "correction mean" in line
    # the traces keep the columns the block was pooled from
    from sherlearn.results import load_trace, trace_path

    trace = load_trace(trace_path(tmp_path, 0))
    assert {"safety.guards", "safety.barrier_active", "safety.correction"} <= set(trace)
