"""sherlearn.evaluate's worker pool: per-worker state in a WorkerContext, errors and dead
workers reach the parent, a given environment runs every episode in this process."""

from __future__ import annotations

from pathlib import Path

import pytest

from sherlearn import evaluate as ev
from sherlearn.agents import parse_agent
from sherlearn.errors import ConfigError

POLICIES = '''
import os
import numpy as np

class Boom:
    def __call__(self, obs):
        raise ValueError("boom in the policy")

def boom():
    return Boom()

class Dies:
    def __call__(self, obs):
        os._exit(3)

def dies():
    return Dies()
'''


@pytest.fixture()
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "pool_pols.py").write_text(POLICIES)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "pool_pols"


def test_a_workers_error_is_raised_in_the_parent(plugins: str) -> None:
    jobs = ev.make_jobs(ev.resolve_agent(f"{plugins}:boom"), 2, time_limit_s=0.05)
    with pytest.raises(ValueError, match="boom in the policy"):
        ev.run_jobs(jobs, workers=2, progress=False)


def test_a_dead_worker_is_named(plugins: str) -> None:
    jobs = ev.make_jobs(parse_agent(f"{plugins}:dies"), 2, time_limit_s=0.05)
    with pytest.raises(RuntimeError, match="worker process died"):
        ev.run_jobs(jobs, workers=2, progress=False)


def test_a_given_env_runs_every_episode_here_and_stays_open() -> None:
    from sherlearn.env.factory import make_env

    env = make_env(safety="paper", time_limit_s=0.1)
    jobs = ev.make_jobs(ev.resolve_agent("scripted"), 2, seed=5, safety="paper",
                        time_limit_s=0.1)
    try:
        given = ev.run_jobs(jobs, workers=2, progress=False, env=env)
        env.reset(seed=0)  # not closed by run_jobs
    finally:
        env.close()
    made = ev.run_jobs(jobs, workers=1, progress=False)
    assert [r.metrics.to_dict() for r in given] == [r.metrics.to_dict() for r in made]
    with pytest.raises(ConfigError, match="simulated pair"):
        ev.WorkerContext(env).env(ev.EpisodeJob(0, 0, parse_agent("scripted"),
                                                video_path="x.mp4"))


def test_checkpoints_are_built_once_per_context(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from sherlearn.agents import CheckpointConfig

    built: list[int | None] = []

    def build(self: CheckpointConfig, ctx: object) -> object:
        built.append(getattr(ctx, "seed", None))
        return ev.RandomPolicy(0)

    monkeypatch.setattr(CheckpointConfig, "build", build)
    ctx = ev.WorkerContext()
    try:
        for job in ev.make_jobs(CheckpointConfig(str(tmp_path)), 3, seed=2, time_limit_s=0.05):
            ctx.run(job)
    finally:
        ctx.close()
    assert built == [2]
