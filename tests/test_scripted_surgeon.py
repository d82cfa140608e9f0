"""The scripted surgeon, the demonstrator for everything downstream, completes the trial."""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

N_TRIALS = 50


def one(seed: int) -> tuple[bool, float, float]:
    import sherlearn.env  # noqa: F401
    from sherlearn.env.factory import make_env
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    tr = run_episode(make_env(safety="barrier"), ScriptedSurgeon(), seed=seed)
    f = np.asarray(tr.sclera_force)
    fmax = float(max(np.hypot(f[:, 0], f[:, 1]).max(), np.hypot(f[:, 2], f[:, 3]).max()))
    return tr.success, tr.completion_time_s, fmax


def test_scripted_surgeon_completes_95_percent_of_50_seeded_trials() -> None:
    # spawn, not fork: earlier tests in this process may hold torch's thread pools and an
    # EGL context (v1's vision step), which a forked child deadlocks on
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(one, range(N_TRIALS)))
    ok = sum(r[0] for r in results)
    print(f"scripted surgeon: {ok}/{N_TRIALS} trials, mean time "
          f"{np.mean([r[1] for r in results]):.2f} s, max |F_s| "
          f"{max(r[2] for r in results) * 1e3:.1f} mN")
    assert ok >= 0.95 * N_TRIALS
    assert max(r[2] for r in results) <= 0.120
