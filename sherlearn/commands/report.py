"""``sherlearn report``: the paper's tables and figures from eval outputs and datasets."""

from __future__ import annotations

import argparse
from pathlib import Path

from sherlearn.commands._args import check_input, check_output_folder
from sherlearn.params import SCLERA_LIMIT_N


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "report", help="tables and figures, per condition and hand, as Markdown and HTML",
        description="Group episodes by condition and write the paper's tables (mean ± SD per "
        "condition and hand, Welch's t-test p-values) and figures (bar charts of mean and max "
        f"sclera force and time over {SCLERA_LIMIT_N * 1e3:g} mN; a force trace with the AFC's desired force). "
        "INPUTs are eval output folders (metrics.json) or LeRobot datasets (recorded, or "
        "imported from real SHER logs).",
    )
    p.add_argument("inputs", nargs="+", type=Path, metavar="INPUT",
                   help="eval output folders or dataset folders")
    p.add_argument("--output", type=Path, required=True, help="folder for the report")
    p.add_argument("--force", action="store_true", help="overwrite what --output already holds")
    p.add_argument("--title", default="sherlearn report", help="report title")
    p.add_argument("--group-by", nargs="+", default=None, metavar="KEY",
                   help="condition keys that define the groups (default: posture mode policy "
                   "safety operator condition dataset; an episode's 'label' wins)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for path in args.inputs:
        check_input(path, "INPUT", folder=True)
    check_output_folder(args.output, "--output", force=args.force)
    from sherlearn.report import report_from_paths

    files = report_from_paths(args.inputs, args.output, title=args.title,
                              group_by=args.group_by)
    print(f"report in {files.markdown} and {files.html} ({len(files.figures)} figures)")
    return 0
