"""``sherlearn import PATH... --root DIR``: recorded sessions into a sherlearn dataset."""

from __future__ import annotations

import argparse
from pathlib import Path

from sherlearn.commands._args import check_input, check_output_folder, positive_int
from sherlearn.params import CONTROL_RATE_HZ


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "import", help="import real SHER robot logs (CSV), other CSVs, ROS 1/2 bags and MCAP",
        description="Import recorded sessions as a LeRobot dataset with sherlearn's features, "
        "one episode per file: SHER robot-log CSVs (recognised by their header), other CSV "
        "layouts through --column-map, ROS 1 bags, ROS 2 bags and MCAP files through "
        "--topic-map (default: the real pair's topics). Values a source lacks are NaN.",
    )
    p.add_argument("paths", nargs="*", type=Path, metavar="PATH",
                   help="files or folders (folders: every .csv, .bag, .mcap and ROS 2 bag in them)")
    p.add_argument("--root", type=Path, help="dataset folder to create (or append to with --resume)")
    p.add_argument("--repo-id", default="sherlearn/imported", help="dataset repo id")
    p.add_argument("--fps", type=positive_int, default=None,
                   help="dataset frame rate (default: the CSVs' measured rate, rounded; bags: "
                   f"{CONTROL_RATE_HZ})")
    p.add_argument("--column-map", type=Path, default=None,
                   help="YAML/JSON column map for CSVs that are not SHER robot logs")
    p.add_argument("--topic-map", type=Path, default=None,
                   help="YAML/JSON topic map for bags (default: the live backend's topics)")
    p.add_argument("--resume", action="store_true", help="append to the dataset at --root")
    p.add_argument("--print-column-map", action="store_true",
                   help="print the built-in SHER robot-log column map (a template) and exit")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sherlearn.errors import ConfigError
    from sherlearn.importers import import_paths, load_column_map, load_topic_map
    from sherlearn.importers.csv_log import SHER_ROBOT_LOG

    if args.print_column_map:
        import yaml

        print(yaml.safe_dump(SHER_ROBOT_LOG, sort_keys=False), end="")
        return 0
    if not args.paths:
        raise ConfigError("give at least one PATH to import")
    if args.root is None:
        raise ConfigError("--root DIR is required (the dataset folder to write)")
    for path in args.paths:
        check_input(path, "PATH")
    for flag, path in (("--column-map", args.column_map), ("--topic-map", args.topic_map)):
        if path is not None:
            check_input(path, flag, folder=False)
    if args.resume:
        check_input(args.root, "--resume: the dataset folder --root", folder=True)
    else:
        check_output_folder(args.root, "--root", hint="--resume to append to it")
    cmap = load_column_map(args.column_map) if args.column_map else None
    tmap = load_topic_map(args.topic_map) if args.topic_map else None
    res = import_paths(args.paths, args.root, fps=args.fps, column_map=cmap, topic_map=tmap,
                       repo_id=args.repo_id, resume=args.resume)
    for index, name, frames in res.episodes:
        print(f"episode {index}: {name} ({frames} frames)")
    print(f"imported {len(res.episodes)} episodes at {res.fps} fps into {res.root}")
    return 0
