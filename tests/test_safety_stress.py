"""10^5 ticks of hostile nominal commands in MuJoCo: barrier mode holds the sclera-force limit.

Paper mode is run by benchmarks/safety_stress.py for the figures (it may exceed the limit, as
the paper's robots did); here only the barrier's promise is asserted.
"""

from sherlearn.safety.stress import SCENARIOS, run_stress

TICKS = 100_000


def test_barrier_holds_120mN_and_joint_limits_under_hostile_commands() -> None:
    res = run_stress("barrier", TICKS // len(SCENARIOS), seed=0)
    assert res.ticks == TICKS
    for arm in ("right", "left"):
        assert res.max_true_force_mN[arm] <= 120.0, res.per_scenario
        assert res.max_read_force_mN[arm] <= 120.0, res.per_scenario
    assert res.joint_excess == 0.0
