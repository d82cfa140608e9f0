"""``sherlearn view``: lerobot's dataset viewer (rerun) with the sclera forces and safety layer."""

from __future__ import annotations

import argparse
from pathlib import Path

from sherlearn.commands._args import check_input, nonnegative_int, positive_int
from sherlearn.params import AFC_THRESHOLD_N, SCLERA_LIMIT_N


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "view", help="lerobot's dataset viewer, with sclera forces and the safety layer",
        description="Show one episode of a dataset in rerun: lerobot-dataset-viz's own views "
        "(camera images, observation.state, action) plus |F_s| per arm in mN with the "
        f"{AFC_THRESHOLD_N * 1e3:g} mN threshold and {SCLERA_LIMIT_N * 1e3:g} mN limit lines, "
        "and every other feature (FBG forces, tool poses, "
        "safety.*). lerobot's viewer alone plots observation.state and action only. Needs "
        "rerun (pip install 'lerobot[viz]').",
    )
    p.add_argument("--root", type=Path, required=True, help="dataset folder")
    p.add_argument("--episode", type=nonnegative_int, default=0, help="episode index (default 0)")
    p.add_argument("--repo-id", default=None, help="repo id (default: the dataset's)")
    p.add_argument("--save", type=Path, default=None, metavar="DIR",
                   help="write DIR/<repo>_episode_<N>.rrd instead of opening the viewer "
                   "(open it later with `rerun FILE.rrd`)")
    p.add_argument("--batch-size", type=positive_int, default=32,
                   help="frames per batch of lerobot's loader (default 32)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_input(args.root, "the dataset folder --root", folder=True)
    from sherlearn.record.view import view_episode

    res = view_episode(args.root, args.episode, repo_id=args.repo_id, save_dir=args.save,
                       batch_size=args.batch_size)
    where = f"saved {res.rrd} (open with `rerun {res.rrd}`)" if res.rrd else "sent to the viewer"
    print(f"episode {args.episode}: lerobot's views + {len(res.series)} sherlearn series "
          f"{where}")
    return 0
