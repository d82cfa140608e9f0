"""Markdown and HTML renderings of a report (tables as data in, text out; no I/O)."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sherlearn.metrics import Limits
from sherlearn.report.tables import (
    ARMS,
    EPISODE_COLUMNS,
    HAND,
    SAFETY_COLUMNS,
    ConditionSummary,
    force_columns,
    p_metrics,
)

Table = tuple[list[str], list[list[str]]]


def fmt(x: Any, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}f}"


def pm(stat: tuple[float, float, int], digits: int = 2) -> str:
    mean, sd, n = stat
    if n == 0:
        return "n/a"
    return f"{fmt(mean, digits)} ± {fmt(sd, digits)}"


def fmt_p(p: Any) -> str:
    if p is None or (isinstance(p, float) and not math.isfinite(p)):
        return "n/a"
    s = f"{p:.4f}" if p >= 1e-4 else f"{p:.2e}"
    return s + (" *" if p < 0.05 else "")


def main_table(summary: dict[str, ConditionSummary], limits: Limits | None = None) -> Table:
    columns = force_columns(limits)
    head = ["condition", "hand", "N", "success (95% CI)", *(h for _, h in columns)]
    rows = []
    for s in summary.values():
        succ = (f"{s.successes}/{s.known} ({fmt(s.ci95[0])}–{fmt(s.ci95[1])})" if s.known
                else "n/a")
        for arm in ARMS:
            rows.append([s.label, HAND[arm], str(s.n), succ,
                         *(pm(s.arms[arm][m]) for m, _ in columns)])
    return head, rows


def episode_table(summary: dict[str, ConditionSummary]) -> Table:
    head = ["condition", "N", *(h for _, h in EPISODE_COLUMNS)]
    rows = [[s.label, str(s.n), *(pm(s.episode[m]) for m, _ in EPISODE_COLUMNS)]
            for s in summary.values()]
    return head, rows


def safety_table(summary: dict[str, ConditionSummary]) -> Table:
    head = ["condition", "hand", *(h for _, h in SAFETY_COLUMNS)]
    rows = [[s.label, HAND[arm], *(pm(s.arms[arm][m]) for m, _ in SAFETY_COLUMNS)]
            for s in summary.values() for arm in ARMS]
    return head, rows


def p_table(rows_in: Sequence[dict[str, Any]], limits: Limits | None = None) -> Table:
    columns = p_metrics(limits)
    head = ["comparison", "hand", *(h for _, h in columns)]
    show_paper = any(r.get(m + "__paper") is not None for r in rows_in for m, _ in columns)
    rows = []
    for r in rows_in:
        cells = []
        for m, _ in columns:
            c = fmt_p(r[m])
            if show_paper:
                c += f" (paper {fmt_p(r.get(m + '__paper'))})"
            cells.append(c)
        rows.append([f"{r['a']} vs {r['b']}", HAND[r["arm"]], *cells])
    return head, rows


def paper_table(rows_in: Sequence[dict[str, Any]]) -> Table:
    head = ["condition", "hand", "metric", "paper (mean ± SD)", "sherlearn sim (mean ± SD)"]
    rows = [[r["condition"], HAND.get(r["arm"], "both"), r["metric"],
             f"{fmt(r['paper_mean'])} ± {fmt(r['paper_sd'])}",
             pm((r["ours_mean"], r["ours_sd"], r["n"]))] for r in rows_in]
    return head, rows


def markdown_table(table: Table) -> str:
    head, rows = table
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows]
    return "\n".join(lines)


def html_table(table: Table) -> str:
    head, rows = table
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


Section = tuple[str, Table | None, str]  # title, table, text


def markdown(title: str, intro: str, sections: Sequence[Section],
             figures: Sequence[tuple[str, Path]], base: Path) -> str:
    out = [f"# {title}", "", intro, ""]
    for name, table, text in sections:
        out += [f"## {name}", ""]
        if text:
            out += [text, ""]
        if table is not None:
            out += [markdown_table(table), ""]
    out += ["## Figures", ""]
    for caption, path in figures:
        out += [f"![{caption}]({path.relative_to(base).as_posix()})", "", f"*{caption}*", ""]
    return "\n".join(out)


CSS = """body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}
th,td{border:1px solid #bbb;padding:3px 6px;text-align:right}
th{background:#eee}td:first-child,td:nth-child(2){text-align:left}
figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}"""

CHECK_SCRIPT = """<script>
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var ok = imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length;
  document.body.setAttribute('data-images-loaded', ok + '/' + imgs.length);
  document.body.setAttribute('data-tables', String(document.querySelectorAll('table').length));
});
</script>"""


def html_page(title: str, intro: str, sections: Sequence[Section],
              figures: Sequence[tuple[str, Path]]) -> str:
    """A self-contained page: the figures are embedded as base64 PNGs."""
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1><p>{html.escape(intro)}</p>"]
    for name, table, text in sections:
        parts.append(f"<h2>{html.escape(name)}</h2>")
        if text:
            parts.append(f"<p>{html.escape(text)}</p>")
        if table is not None:
            parts.append(html_table(table))
    parts.append("<h2>Figures</h2>")
    for caption, path in figures:
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f"<figure><img alt='{html.escape(caption)}' "
                     f"src='data:image/png;base64,{data}'>"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts.append(CHECK_SCRIPT + "</body></html>")
    return "\n".join(parts)
