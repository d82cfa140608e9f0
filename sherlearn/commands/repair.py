"""``sherlearn repair``: a damaged dataset back to its last good state (a backup of the rest)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "repair", help="restore a damaged dataset to its last good state (keeps a backup)",
        description="Keep the longest run of episodes 0..m-1 whose files are all intact "
        "(present, the size recorded when saved, a readable parquet footer), move every other "
        "file (damaged files, later episodes, files of an interrupted save) to "
        "<root>.repair-<UTC time>/, and write info.json, stats.json and the episode "
        "conditions for those m episodes. Nothing is deleted. On an intact dataset it only "
        "completes a save that a kill interrupted.",
    )
    p.add_argument("--root", type=Path, required=True, help="dataset folder")
    p.add_argument("--dry-run", action="store_true", help="say what would be done; change nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sherlearn.record.repair import repair

    res = repair(args.root, dry_run=args.dry_run)
    for line in res.lines:
        print(line)
    verb = "would hold" if args.dry_run else "holds"
    print(f"{args.root} {verb} {res.episodes} episode(s), {res.frames} frames"
          + (f"; {len(res.dropped)} dropped" if res.dropped else ""))
    return 0
