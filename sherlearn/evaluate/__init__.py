"""Evaluation rollouts: an agent in the MuJoCo pair (or a given robot env) with the safety
layer in the loop.

    spec --resolve_agent--> AgentConfig (sherlearn.agents; picklable)
    EpisodeJob(seed = S + k) x N --run_jobs(workers)--> WorkerContext.run per worker:
        env + robot.runner.run_episode -> EpisodeResult(metrics, force trace, frames, video)
    --> write_eval_output: DIR/metrics.json, DIR/traces/*.npz (sherlearn.results)

=========  =====================================================================
jobs.py    EpisodeJob, EpisodeResult, make_jobs, resolve_agent, WorkerContext, run_job
pool.py    run_jobs: worker processes, each with its own WorkerContext
output.py  metrics_document, write_eval_output, record_results (--record)
=========  =====================================================================

Agents are anything :func:`sherlearn.agents.make_agent` builds: ``scripted``, ``random``,
``operator:MODE:POSTURE``, a checkpoint folder, ``package.module:factory``, ...
"""

from sherlearn.agents import RandomPolicy, env_features
from sherlearn.evaluate.jobs import (
    RENDER_EVERY,
    EpisodeJob,
    EpisodeResult,
    WorkerContext,
    make_jobs,
    resolve_agent,
    run_job,
    write_video,
)
from sherlearn.evaluate.output import (
    EvalSummary,
    metrics_document,
    record_results,
    write_eval_output,
)
from sherlearn.evaluate.pool import default_workers, run_jobs
from sherlearn.results import TRACE_KEYS, load_trace

resolve_policy = resolve_agent
"""The older name of :func:`resolve_agent`."""

__all__ = [
    "RENDER_EVERY", "TRACE_KEYS", "EpisodeJob", "EpisodeResult", "EvalSummary", "RandomPolicy",
    "WorkerContext", "default_workers", "env_features", "load_trace", "make_jobs",
    "metrics_document", "record_results", "resolve_agent", "resolve_policy", "run_job",
    "run_jobs", "write_eval_output", "write_video",
]
