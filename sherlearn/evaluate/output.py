"""What eval writes: DIR/metrics.json and DIR/traces/*.npz (sherlearn.results), and the
rollouts as a LeRobot dataset (--record). The figures are the command's (sherlearn.report)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sherlearn.errors import ConfigError
from sherlearn.evaluate.jobs import EpisodeResult
from sherlearn.metrics import SAFE_BY_ITSELF_KEY, aggregate, jsonable, safe_by_itself
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.results import save_trace, trace_path, write_metrics


@dataclass
class EvalSummary:
    metrics: dict[str, Any]
    output: Path
    figures: list[Path] = field(default_factory=list)


def metrics_document(results: Sequence[EpisodeResult], condition: dict[str, Any],
                     extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The metrics.json document: the aggregate (DESIGN.md section 4), the condition,
    ``safe_by_itself`` (the barrier's and each guard's % of ticks and the correction, per arm,
    pooled over every tick of every episode: sherlearn.metrics.safe_by_itself) and
    ``per_episode`` (seed, success and each arm's figures)."""
    per = []
    for r in results:
        row = r.metrics.to_dict()
        row["seed"] = r.seed
        row["index"] = r.index
        row["task"] = r.task
        if r.condition:
            row["condition"] = r.condition
        if r.video:
            row["video"] = r.video
        per.append(row)
    doc = {"format": "sherlearn.eval/1", "condition": condition, **(extra or {}),
           **aggregate([r.metrics for r in results])}
    doc[SAFE_BY_ITSELF_KEY] = jsonable(safe_by_itself([r.trace for r in results]))
    doc["per_episode"] = per
    return doc


def write_eval_output(output: Path, results: Sequence[EpisodeResult], condition: dict[str, Any],
                      extra: dict[str, Any] | None = None) -> EvalSummary:
    """Write DIR/metrics.json and DIR/traces/episode_XXXX.npz."""
    doc = metrics_document(results, condition, extra)
    write_metrics(output, doc)
    (output / "traces").mkdir(exist_ok=True)
    for r in results:
        save_trace(trace_path(output, r.index), r.trace)
    return EvalSummary(doc, output)


def record_results(root: Path, results: Sequence[EpisodeResult], fps: int = CONTROL_RATE_HZ,
                   repo_id: str = "local/sherlearn-eval") -> Path:
    """Write the rollouts as a LeRobot dataset through sherlearn.record's EpisodeWriter; the
    condition of each episode holds its condition, seed and outcome."""
    from sherlearn.record import EpisodeWriter

    writer = EpisodeWriter.create(root, repo_id=repo_id, fps=fps, use_video=False,
                                  checkpoint_every=max(1, len(results)))
    for r in results:
        if r.frames is None:
            raise ConfigError("internal: results have no frames; make_jobs(keep_frames=True)")
        n = len(next(iter(r.frames.values())))
        for t in range(n):
            writer.add_frame({k: v[t] for k, v in r.frames.items()}, r.task)
        m = r.metrics
        writer.save_episode({**r.condition, "seed": r.seed, "success": m.success,
                             "completion_time_s": m.completion_time_s,
                             "pins_touched": m.pins_touched, "retina_contacts": m.retina_contacts,
                             "tracking_error_mean_um": _num(m.tracking_error_mean_um),
                             "tracking_error_max_um": _num(m.tracking_error_max_um)})
    writer.finalize()
    return root


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None
