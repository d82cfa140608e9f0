"""``sherlearn report``: the paper's tables and figures from eval outputs and datasets.

    inputs --sources.load_inputs--> episodes --tables.group/summarize/p_values-->
    figures (bar charts, force trace) --render--> report.md, report.html, report.json
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sherlearn.errors import DatasetError
from sherlearn.metrics import Limits
from sherlearn.report.sources import ReportEpisode, load_inputs


@dataclass(frozen=True)
class ReportFiles:
    markdown: Path
    html: Path
    data: Path
    figures: tuple[Path, ...]


def build_report(episodes: Sequence[ReportEpisode], output: Path,
                 title: str = "sherlearn report", note: str = "",
                 group_by: Sequence[str] | None = None,
                 limits: Limits | None = None) -> ReportFiles:
    """Write report.md, report.html (figures embedded), report.json and figures/*.png.

    Args:
        group_by: condition keys that define the groups (default
            :data:`~sherlearn.report.sources.GROUP_KEYS`).
        limits: the force levels the episodes were counted against (default: what their
            metrics say, :func:`~sherlearn.report.tables.report_limits`); the tables, figures
            and text name them.
    """
    from sherlearn.metrics import jsonable
    from sherlearn.report import render, tables

    if not episodes:
        raise DatasetError("no episodes to report on")
    lim = tables.report_limits(episodes, limits)
    groups = tables.group(episodes, group_by)
    summary = tables.summarize(groups, lim)
    pvals = tables.p_values(groups, lim)
    paper = tables.paper_comparison(summary)
    figures = _figures(groups, summary, output / "figures", lim)
    n = sum(s.n for s in summary.values())
    intro = (f"{n} episodes in {len(summary)} condition(s). Mean ± SD over episodes; SD with "
             "ddof=1. p-values: Welch's t-test (scipy.stats.ttest_ind, equal_var=False), "
             "* marks p < 0.05. DH = dominant hand (right robot, SHER 2.1), NDH = non-dominant "
             "(left, SHER 2.0). " + note)
    sections = _sections(summary, pvals, paper, lim)
    output.mkdir(parents=True, exist_ok=True)
    md = output / "report.md"
    md.write_text(render.markdown(title, intro, sections, figures, output))
    page = output / "report.html"
    page.write_text(render.html_page(title, intro, sections, figures))
    data = output / "report.json"
    data.write_text(json.dumps(jsonable({
        "conditions": {k: _summary_dict(s) for k, s in summary.items()},
        "p_values": pvals, "paper_comparison": paper, "limits": lim.to_dict(),
    }), indent=2, allow_nan=False))
    return ReportFiles(md, page, data, tuple(p for _, p in figures))


def _figures(groups: dict[str, list[ReportEpisode]], summary: dict[str, Any], figdir: Path,
             lim: Limits) -> list[tuple[str, Path]]:
    """(caption, png) of the bar charts, the per-trial figure and a force trace per group."""
    from sherlearn.report import figures as figs
    from sherlearn.report import tables

    figdir.mkdir(parents=True, exist_ok=True)
    limit, threshold = f"{lim.sclera_limit_mN:g} mN", f"{lim.afc_threshold_mN:g} mN"
    bars = figs.bar_charts({c: s.arms for c, s in summary.items()}, figdir / "bars.png", lim)
    trials = figs.per_trial_figure(
        {c: {a: tables.values(eps, a, "sclera_force_mean_mN") for a in tables.ARMS}
         for c, eps in groups.items()}, "mean sclera force [mN]", figdir / "per_trial.png")
    figures = [(f"Mean and max sclera force and % of time over {limit}, mean ± SD per "
                "condition and hand", bars),
               ("Mean sclera force of each trial, per condition and hand", trials)]
    for label, eps in groups.items():
        trace = _first_trace(eps)
        if trace is None:
            continue
        slug = "".join(ch if ch.isalnum() else "_" for ch in label)[:60]
        p = figs.force_trace_figure(trace, figdir / f"force_trace_{slug}.png",
                                    title=f"{label}: episode {eps[0].index}", limits=lim)
        figures.append((f"Sclera force trace, {label} (episode {eps[0].index}): F_x, F_y, |F|, "
                        f"the {threshold} AFC threshold, the {limit} limit and the AFC's "
                        "desired force (dashed)", p))
    return figures


def _sections(summary: dict[str, Any], pvals: list[dict[str, Any]],
              paper: list[dict[str, Any]], lim: Limits) -> list[Any]:
    from sherlearn.metrics import INTERVENTION_CORRECTION
    from sherlearn.report import render

    correction = f"{INTERVENTION_CORRECTION * 1e3:g} mm/s"
    sections: list[render.Section] = [
        ("Sclera force, handle and tip force per condition and hand",
         render.main_table(summary, lim), ""),
        ("Task per condition", render.episode_table(summary), ""),
        ("Welch's t-test p-values", render.p_table(pvals, lim) if pvals else None,
         "" if pvals else "One condition only: no comparison."),
        ("Safety layer", render.safety_table(summary), "AFC activations count rising edges of "
         "the switching state per axis; interventions are ticks with a fault, an active AFC "
         f"axis, the barrier, or a correction (safety.correction > {correction}: the applied "
         "motion differs from the nominal one's unconstrained tracking)."),
    ]
    if paper:
        sections.append(("Beside the paper", render.paper_table(paper),
                         "The paper's figures (Section IV) for the conditions present here."))
    return sections


def _summary_dict(s: Any) -> dict[str, Any]:
    d = asdict(s)
    d["success_rate"] = s.successes / s.known if s.known else None
    return d


def _first_trace(eps: Sequence[ReportEpisode]) -> Any:
    for e in eps[:3]:
        t = e.load_trace()
        if t is not None and "observation.sclera_force" in t:
            return t
    return None


def report_from_paths(paths: Sequence[Path], output: Path, limits: Limits | None = None,
                      **kw: Any) -> ReportFiles:
    """The report of eval outputs and datasets (a dataset's episodes counted against
    ``limits``, default :class:`~sherlearn.metrics.Limits`)."""
    return build_report(load_inputs(list(paths), limits), output, limits=limits, **kw)
