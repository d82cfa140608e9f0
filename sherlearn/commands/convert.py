"""``sherlearn convert``: a sherlearn MCAP session log -> a LeRobot v3.0 dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from sherlearn.commands._args import check_input, check_output_folder, positive_int


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "convert", help="turn a full-rate MCAP session log into a LeRobot dataset",
        description="Convert the saved episodes of a `sherlearn record` MCAP log into a "
        "LeRobot v3.0 dataset with the same (state) features, tasks and conditions.",
    )
    p.add_argument("log", type=Path, help="the .mcap session log")
    p.add_argument("--root", type=Path, required=True, help="dataset folder to write")
    p.add_argument("--repo-id", default=None, help="repo id (default: the session's)")
    p.add_argument("--fps", type=positive_int, default=None,
                   help="dataset fps (default: the session's; must divide the log rate)")
    p.add_argument("--resume", action="store_true", help="append to an existing dataset")
    p.add_argument("--salvage", action="store_true",
                   help="accept a truncated log (killed session): convert its complete episodes")
    p.add_argument("--include-unsaved", action="store_true",
                   help="also convert re-recorded / interrupted attempts")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_input(args.log, "the session log", folder=False)
    if args.resume:
        check_input(args.root, "--resume: the dataset folder --root", folder=True)
    else:
        check_output_folder(args.root, "--root", hint="--resume to append to it")
    from sherlearn.record.convert import convert_log

    res = convert_log(args.log, args.root, repo_id=args.repo_id, fps=args.fps,
                      resume=args.resume, salvage=args.salvage,
                      include_unsaved=args.include_unsaved)
    note = " (log was truncated: converted what it holds)" if res.truncated else ""
    skipped = f"; skipped {len(res.skipped)} attempt(s)" if res.skipped else ""
    print(f"converted {len(res.episodes)} episode(s) at {res.fps} fps into {args.root}"
          f"{skipped}{note}")
    return 0
