"""Per-episode and aggregate metrics (sherlearn.metrics) on arrays with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sherlearn.errors import ConfigError
from sherlearn.metrics import (
    ARM_METRICS,
    Limits,
    aggregate,
    arm_metric_names,
    arm_metrics,
    columns_from_trace,
    episode_metrics,
    rising_edges,
)
from sherlearn.robot.runner import EpisodeTrace


def _columns(n: int = 100) -> dict[str, np.ndarray]:
    """Right arm: |F| = 50 mN (3-4-5 triangle) for 80 ticks, 130 mN for 20; left: 10 mN."""
    f = np.zeros((n, 4))
    f[:, 0], f[:, 1] = 0.030, 0.040
    f[80:, 0], f[80:, 1] = 0.050, 0.120
    f[:, 2] = 0.010
    afc = np.zeros((n, 4))
    afc[80:90, 0] = 1.0
    afc[95:, 0] = 1.0
    afc[82:84, 1] = 1.0
    bar = np.zeros((n, 2))
    bar[50:60, 1] = 1.0
    fault = np.zeros((n, 2))
    fault[10, 0] = 3
    fault[11, 0] = 1
    wrench = np.zeros((n, 12))
    wrench[:, 0:3] = (0.3, 0.4, 0.0)  # right handle force 0.5 N
    wrench[:, 9:12] = (0.0, 0.0, 0.002)  # left handle torque 2 mN m
    tip = np.zeros((n, 6))
    tip[:, 2] = 0.004
    tip[40, 2] = 0.020
    return {
        "timestamp": np.arange(n) * 0.01,
        "observation.sclera_force": f,
        "observation.tip_force": tip,
        "observation.handle_wrench": wrench,
        "safety.afc_active": afc,
        "safety.desired_force": np.zeros((n, 4)),
        "safety.barrier_active": bar,
        "safety.fault": fault,
        "safety.correction": np.zeros((n, 2)),
    }


def test_rising_edges() -> None:
    assert rising_edges(np.array([0, 1, 1, 0, 1, 0, 0, 1])) == 3
    assert rising_edges(np.array([1, 1, 0])) == 1  # active from the first sample counts
    assert rising_edges(np.array([[0, 1], [1, 1], [0, 0], [1, 1]])) == 4
    assert rising_edges(np.zeros((0, 2))) == 0


def test_arm_metrics_known_values() -> None:
    cols = _columns()
    r = arm_metrics(cols, "right")
    assert r.sclera_force_mean_mN == pytest.approx(0.8 * 50 + 0.2 * 130)
    assert r.sclera_force_max_mN == pytest.approx(130.0)
    assert r.pct_time_sclera_over_limit == pytest.approx(20.0)
    assert r.pct_time_sclera_over_threshold == pytest.approx(20.0)
    assert r.afc_activations == 3  # x: 80 and 95; y: 82
    assert r.pct_time_afc_active == pytest.approx(15.0)
    assert r.fault_ticks == 2 and r.qp_failures == 1
    assert r.handle_force_mean_N == pytest.approx(0.5)
    assert r.tip_force_mean_mN == pytest.approx((99 * 4 + 20) / 100)
    assert r.tip_force_max_mN == pytest.approx(20.0)
    assert r.pct_time_intervened == pytest.approx(17.0)  # 15 AFC + 2 faults
    left = arm_metrics(cols, "left")
    assert left.sclera_force_mean_mN == pytest.approx(10.0)
    assert left.pct_time_sclera_over_limit == 0.0
    assert left.barrier_activations == 1 and left.pct_time_barrier_active == pytest.approx(10.0)
    assert left.handle_torque_mean_Nm == pytest.approx(0.002)
    assert left.afc_activations == 0


def test_missing_optional_features_give_nan() -> None:
    cols = {"observation.sclera_force": _columns()["observation.sclera_force"]}
    m = episode_metrics(cols)
    r = m.arms["right"]
    assert r.sclera_force_max_mN == pytest.approx(130.0)
    for name in ("tip_force_mean_mN", "handle_force_mean_N", "afc_activations",
                 "pct_time_intervened", "qp_failures"):
        assert math.isnan(getattr(r, name)), name
    assert m.success is None and math.isnan(m.completion_time_s)
    d = m.to_dict()
    assert d["arms"]["right"]["tip_force_mean_mN"] is None  # JSON-ready


def test_norm_only_columns_and_time_from_timestamps() -> None:
    # an imported real log may hold only |F_s| per arm, at its own rate
    norm = np.array([[0.05, np.nan], [0.13, np.nan], [0.11, np.nan], [0.02, np.nan]])
    m = episode_metrics({"observation.sclera_force_norm": norm,
                         "timestamp": np.array([0.0, 0.005, 0.010, 0.015])})
    assert m.arms["right"].sclera_force_max_mN == pytest.approx(130.0)
    assert m.arms["right"].pct_time_sclera_over_limit == pytest.approx(25.0)
    assert m.arms["right"].pct_time_sclera_over_threshold == pytest.approx(50.0)
    assert math.isnan(m.arms["left"].sclera_force_mean_mN)
    assert m.completion_time_s == pytest.approx(0.020)


def test_no_sclera_force_raises() -> None:
    with pytest.raises(KeyError):
        episode_metrics({"observation.tip_force": np.zeros((3, 6))})


def _trace(cols: dict[str, np.ndarray]) -> EpisodeTrace:
    n = len(cols["timestamp"])
    tr = EpisodeTrace(seed=7, task="t", vessel_order=("red",))
    for t in range(n):
        tr.time_s.append(0.01 * (t + 1))
        tr.sclera_force.append(cols["observation.sclera_force"][t].astype(np.float32))
        tr.true_sclera_force.append(cols["observation.sclera_force"][t])
        tr.desired_force.append(cols["safety.desired_force"][t].astype(np.float32))
        tr.afc_active.append(cols["safety.afc_active"][t].astype(np.float32))
        tr.barrier_active.append(cols["safety.barrier_active"][t].astype(np.float32))
        tr.fault.append(cols["safety.fault"][t].astype(np.float32))
        tr.correction.append(cols["safety.correction"][t].astype(np.float32))
        tr.tip_force_norm.append(float(np.linalg.norm(cols["observation.tip_force"][t, :3])))
        tr.tracking_error_m.append(50e-6)
        tr.handle_wrench.append(cols["observation.handle_wrench"][t].astype(np.float32))
    tr.success, tr.pins_touched, tr.retina_contacts = True, ("red",), 0
    tr.completion_time_s, tr.steps = 1.0, n
    return tr


def test_trace_and_columns_give_the_same_metrics() -> None:
    cols = _columns()
    trace = _trace(cols)
    from_trace = episode_metrics(trace)
    from_cols = episode_metrics(cols, {"seed": 7, "success": True, "completion_time_s": 1.0})
    for name in ARM_METRICS:
        for arm in ("right", "left"):
            a = from_trace.arms[arm].to_dict()[name]
            b = from_cols.arms[arm].to_dict()[name]
            if arm == "left" and name.startswith("tip_force"):
                continue  # the trace keeps the right tool's tip force only
            assert a == pytest.approx(b, rel=1e-5, nan_ok=True), (arm, name)
    assert from_trace.seed == 7 and from_trace.success is True
    assert from_trace.tracking_error_mean_um == pytest.approx(50.0)
    assert from_trace.pins_touched == 1
    assert columns_from_trace(trace)["observation.sclera_force"].shape == (100, 4)


def test_aggregate_layout_and_values() -> None:
    cols = _columns()
    eps = [episode_metrics(cols, {"seed": s, "success": s % 2 == 0, "completion_time_s": 10.0 + s})
           for s in range(4)]
    agg = aggregate(eps)
    assert agg["episodes"] == 4 and agg["success_rate"] == 0.5
    lo, hi = agg["success_rate_ci95"]
    assert 0.0 < lo < 0.5 < hi < 1.0
    assert agg["completion_time_s"]["mean"] == pytest.approx(11.5)
    assert agg["completion_time_s"]["sd"] == pytest.approx(np.std([10, 11, 12, 13], ddof=1))
    right = agg["arms"]["right"]
    assert right["sclera_force_max_mN"]["max"] == pytest.approx(130.0)
    assert right["pct_time_sclera_over_120mN"]["mean"] == pytest.approx(20.0)
    assert agg["arms"]["left"]["tip_force_mean_mN"]["n"] == 4
    assert agg["completion_time_success_s"]["n"] == 2


def test_all_nan_features_count_as_missing() -> None:
    """An imported log: right arm only, tip F_z not logged, no safety-layer features (NaN)."""
    cols = _columns()
    n = len(cols["timestamp"])
    cols["observation.sclera_force"][:, 2:] = np.nan
    cols["observation.tip_force"][:, 2] = np.nan
    cols["observation.tip_force"][:, 0] = 0.003
    for key in ("safety.afc_active", "safety.barrier_active", "safety.fault",
                "safety.correction", "safety.desired_force"):
        cols[key] = np.full((n, cols[key].shape[1]), np.nan)
    r, left = arm_metrics(cols, "right"), arm_metrics(cols, "left")
    assert r.sclera_force_max_mN == pytest.approx(130.0)
    assert r.tip_force_mean_mN == pytest.approx(3.0)  # the known components' norm
    for name in ("afc_activations", "pct_time_afc_active", "fault_ticks", "qp_failures",
                 "pct_time_intervened", "barrier_activations"):
        assert math.isnan(getattr(r, name)), name
    assert math.isnan(left.sclera_force_mean_mN) and math.isnan(left.pct_time_sclera_over_limit)


def test_the_default_limits_are_the_params_ones_and_keep_the_design_names() -> None:
    from sherlearn import params

    lim = Limits()
    assert (lim.sclera_limit_n, lim.afc_threshold_n) == (params.SCLERA_LIMIT_N,
                                                         params.AFC_THRESHOLD_N)
    assert lim.to_dict() == {"sclera_limit_mN": 120.0, "afc_threshold_mN": 100.0}
    # DESIGN.md section 4's names hold at the default limit
    assert "pct_time_sclera_over_120mN" in ARM_METRICS
    assert "pct_time_sclera_over_100mN" in ARM_METRICS
    m = episode_metrics(_columns()).to_dict()
    assert m["limits"] == lim.to_dict()
    assert set(ARM_METRICS) == set(m["arms"]["right"])
    agg = aggregate([episode_metrics(_columns())])
    assert agg["limits"] == lim.to_dict() and set(agg["arms"]["right"]) == set(ARM_METRICS)


def test_another_limit_is_counted_and_named() -> None:
    lim = Limits(sclera_limit_n=0.140, afc_threshold_n=0.060)
    cols = _columns()  # right: 50 mN for 80 ticks, 130 mN for 20
    r = arm_metrics(cols, "right", lim)
    assert r.pct_time_sclera_over_limit == 0.0  # 130 mN is under 140
    assert r.pct_time_sclera_over_threshold == pytest.approx(20.0)
    m = episode_metrics(cols, limits=lim)
    doc = m.to_dict()
    assert doc["limits"] == pytest.approx({"sclera_limit_mN": 140.0, "afc_threshold_mN": 60.0})
    right = doc["arms"]["right"]
    assert right["pct_time_sclera_over_140mN"] == 0.0
    assert right["pct_time_sclera_over_60mN"] == pytest.approx(20.0)
    assert "pct_time_sclera_over_120mN" not in right
    assert set(right) == set(arm_metric_names(lim))
    agg = aggregate([m, m])
    assert agg["limits"] == doc["limits"]
    assert agg["arms"]["right"]["pct_time_sclera_over_60mN"]["mean"] == pytest.approx(20.0)
    assert Limits.from_dict(doc["limits"]) == lim
    assert Limits.from_dict(None) == Limits()


def test_episodes_over_different_limits_do_not_aggregate() -> None:
    a = episode_metrics(_columns())
    b = episode_metrics(_columns(), limits=Limits(sclera_limit_n=0.150))
    with pytest.raises(ConfigError, match="different limits"):
        aggregate([a, b])
    with pytest.raises(ConfigError, match="different limits"):
        aggregate([a], limits=Limits(afc_threshold_n=0.09))
    with pytest.raises(ConfigError, match="sclera_limit_n"):
        Limits(sclera_limit_n=0.0)
