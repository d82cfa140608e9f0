"""10^5 ticks of hostile nominal commands in MuJoCo: barrier mode holds the sclera-force limit.

Paper mode is run by benchmarks/safety_stress.py for the figures (it may exceed the limit, as
the paper's robots did); here only the barrier's promise is asserted.
"""

from benchmarks.stress import SCENARIOS, run_stress

TICKS = 100_000


def test_barrier_holds_120mN_and_joint_limits_under_hostile_commands() -> None:
    res = run_stress("barrier", TICKS // len(SCENARIOS), seed=0)
    assert res.ticks == TICKS
    for arm in ("right", "left"):
        assert res.max_true_force_mN[arm] <= 120.0, res.per_scenario
        assert res.max_read_force_mN[arm] <= 120.0, res.per_scenario
    assert res.joint_excess == 0.0


def test_guards_hold_at_the_edges_of_the_plant_set() -> None:
    """A seeded subset of benchmarks/safety_plants.py: the softest and the stiffest port, the
    orbit at x0.5 and x2, the hostile streams designed against a one-tick barrier."""
    from dataclasses import replace

    from benchmarks.stress import HOSTILE, run_plant_stress
    from sherlearn.params import AllParams
    from sherlearn.safety.guards import GuardConfig

    base = AllParams()
    cfg = GuardConfig()
    edges = [(30.0, 0.0, 0.5, 2.0), (400.0, 1.0, 2.0, 0.5), (400.0, 0.0, 2.0, 2.0)]
    for k, c, ko, co in edges:
        eye = replace(base.eye, port_stiffness_npm=k, port_damping_nspm=c,
                      orbital_stiffness_nm_per_rad=base.eye.orbital_stiffness_nm_per_rad * ko,
                      orbital_damping_nms_per_rad=base.eye.orbital_damping_nms_per_rad * co)
        plant = AllParams(eye=eye, sensors=replace(base.sensors, bias_sd_n=0.5e-3))
        res = run_plant_stress(plant, HOSTILE, 400, seed=int(k), reset_every=400)
        where = f"port {k} N/m, damping {c}, orbit x{ko}/x{co}: {res}"
        for arm in ("right", "left"):
            assert res.over_true[arm] == 0 and res.over_read[arm] == 0, where
            assert res.min_retina_gap_m[arm] >= 0.0, where
            assert res.max_tip_force_n[arm] <= cfg.tip_force_limit_n, where
            assert res.depth_range_m[arm][0] > 0.0, where  # never out of its port
        assert res.joint_excess == 0.0, where
