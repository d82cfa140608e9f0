"""The scripted expert on v1: succeeds (every pin touched in view), moves smoothly
(band-limited), loads the sclera like a human (tens of mN, not 3), and turns the eye with the
left hand (both tools carried with the eye) so that each pin comes into view."""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from sherlearn.teleop.expert import LowPass2, Setup, deadband, power_below

N_TRIALS = 10


def one(seed: int) -> tuple[bool, float, float, float, float]:
    import sherlearn.env  # noqa: F401
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.env.factory import make_env
    from sherlearn.robot.runner import run_episode

    acts: list[np.ndarray] = []
    expert = make_agent(parse_agent("expert"), seed=seed)
    tr = run_episode(make_env(safety="barrier", version="v1"), expert, seed=seed,
                     on_frame=lambda f, i: acts.append(f["action"].copy()))
    f = np.asarray(tr.true_sclera_force)
    fr, fl = np.hypot(f[:, 0], f[:, 1]), np.hypot(f[:, 2], f[:, 3])
    return (tr.success, power_below(np.array(acts), 0.01), float(fr.mean()),
            float(max(fr.max(), fl.max())), float(fl.mean()))


def test_expert_succeeds_smoothly_with_human_range_forces() -> None:
    # spawn, not fork: earlier tests in this process may hold torch's thread pools and an
    # EGL context (v1's vision step), which a forked child deadlocks on
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(one, range(N_TRIALS)))
    assert sum(r[0] for r in results) >= 0.95 * N_TRIALS
    assert min(r[1] for r in results) >= 0.90  # 90 % of the command power under 5 Hz
    assert min(r[2] for r in results) > 0.015  # the right tool loads the sclera (not 3 mN)
    assert max(r[3] for r in results) <= 0.120  # barrier mode
    assert min(r[4] for r in results) > 0.015  # the left hand turns the eye (and holds it)


def test_power_below_and_filters() -> None:
    t = np.arange(0, 10, 0.01)
    slow = np.sin(2 * np.pi * 1.0 * t)[:, None]
    fast = np.sin(2 * np.pi * 20.0 * t)[:, None]
    assert power_below(slow, 0.01) > 0.99 and power_below(fast, 0.01) < 0.01
    lp = LowPass2(1.0, 0.01, 1)
    out = np.array([lp.step(np.ones(1))[0] for _ in range(300)])
    assert np.all(np.diff(out) >= 0) and out[-1] > 0.99  # no overshoot, settles
    np.testing.assert_array_equal(deadband(np.array([0.03, 0.0]), 0.04), [0.0, 0.0])
    np.testing.assert_allclose(deadband(np.array([0.1, 0.0]), 0.04), [0.06, 0.0])


def test_setup_matches_the_simulated_pair() -> None:
    from sherlearn.robot.sim.pair import SimPair

    pair = SimPair()
    pair.reset()
    setup = Setup()
    for arm in ("right", "left"):
        a = pair.arms[arm]
        np.testing.assert_allclose(a.base_pos, setup.to_world(arm, np.zeros(3)), atol=1e-7)
        np.testing.assert_allclose(a.base_rot, setup.rot(arm), atol=1e-7)
