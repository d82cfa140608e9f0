"""``sherlearn record``: record sessions into a LeRobot dataset, with a full-rate MCAP log."""

from __future__ import annotations

import argparse
from pathlib import Path

from sherlearn.commands._args import (
    check_input,
    check_new_file,
    check_output_folder,
    check_writable,
    nonnegative_float,
    positive_float,
    positive_int,
    seed,
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "record", help="record episodes into a LeRobot v3.0 dataset (+ a full-rate MCAP log)",
        description="Record episodes on the simulated SHER pair (default: the scripted "
        "surgeon, BMAT, sitting) with the safety layer in the loop, into a LeRobot v3.0 "
        "dataset that stores the nominal command as `action` and the safety layer's decision "
        "as `safety.*`, plus a full-rate MCAP log beside it. Keys when a terminal is attached: "
        "right arrow = end the episode early (saved), left arrow = re-record it, esc = stop. "
        "Ctrl-C discards only the episode in progress.",
    )
    from sherlearn.env.factory import add_robot_arguments

    add_robot_arguments(p)
    p.add_argument("--episodes", type=positive_int, default=1, help="episodes to save (default 1)")
    p.add_argument("--root", type=Path, required=True, help="dataset folder")
    p.add_argument("--repo-id", default="sherlearn/demos",
                   help="dataset repo id (a label offline; default sherlearn/demos)")
    p.add_argument("--fps", type=positive_int, default=100,
                   help="dataset fps; must divide the 100 Hz control rate (default 100)")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of episode 0; episode i uses seed+i (default 0)")
    p.add_argument("--safety", default="barrier", choices=["barrier", "paper", "off"],
                   help="safety-layer mode (default barrier)")
    p.add_argument("--mode", default="bmat", choices=["bmat", "bmac"],
                   help="bimanual teleoperation or cooperative (default bmat)")
    p.add_argument("--posture", default="sitting", choices=["sitting", "standing"],
                   help="operator posture (default sitting)")
    p.add_argument("--operator", default="scripted",
                   help="scripted (default), simulated (the simulated surgeon of --mode and "
                   "--posture), another registered name, or package.module:factory")
    p.add_argument("--resume", action="store_true",
                   help="append to the dataset at --root (fps, features, robot type must match)")
    p.add_argument("--episode-time-s", type=positive_float, default=60.0,
                   help="longest episode in seconds (default 60)")
    p.add_argument("--reset-time-s", type=nonnegative_float, default=0.0,
                   help="reset phase between episodes in seconds (default 0)")
    p.add_argument("--video", action="store_true",
                   help="also record observation.images.microscope (MUJOCO_GL=egl)")
    p.add_argument("--video-size", type=positive_int, nargs=2, default=[240, 240],
                   metavar=("H", "W"), help="microscope image size (default 240 240)")
    p.add_argument("--log", type=Path, default=None,
                   help="MCAP log file (default <root>.logs/session-<UTC>.mcap)")
    p.add_argument("--no-log", action="store_true", help="do not write the MCAP log")
    p.add_argument("--no-keyboard", action="store_true", help="do not listen for keys")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (one per episode: episode k/N, simulated seconds "
                   "against the time limit, 100%% of its length when it ends)")
    p.add_argument("--checkpoint-every", type=positive_int, default=1,
                   help="commit the dataset every N episodes (1: a kill loses only the "
                   "episode in progress; default 1)")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    """Refuse what would fail once the dataset is created, before anything is written."""
    from sherlearn.errors import ConfigError
    from sherlearn.record.operators import operator_names

    if args.resume:
        check_input(args.root, "--resume: the dataset folder --root", folder=True)
    else:
        check_output_folder(args.root, "--root", hint="--resume to append to it")
    if args.log is not None and not args.no_log:
        check_new_file(args.log, "--log")
    if ":" not in args.operator and args.operator not in operator_names():
        raise ConfigError(f"unknown --operator {args.operator!r}; choose one of: "
                          f"{', '.join(operator_names())} (or package.module:factory)")


def run(args: argparse.Namespace) -> int:
    from sherlearn.record.session import RecordConfig, record_session

    _check(args)

    cfg = RecordConfig(
        root=args.root, repo_id=args.repo_id, episodes=args.episodes, fps=args.fps,
        seed=args.seed, safety=args.safety, mode=args.mode, posture=args.posture,
        operator=args.operator, resume=args.resume, episode_time_s=args.episode_time_s,
        reset_time_s=args.reset_time_s, video=args.video, video_size=tuple(args.video_size),
        log=not args.no_log, log_path=args.log, keyboard=False if args.no_keyboard else None,
        progress=not args.no_progress, checkpoint_every=args.checkpoint_every,
    )
    from sherlearn.params import SimParams

    cfg.stride(1.0 / SimParams().control_dt_s)  # --fps must divide the control rate: refuse it
    if cfg.log and cfg.log_path is None:
        check_writable(cfg.default_log_path(), "--log (default beside --root)")
    env = None
    if args.robot == "ros":
        from sherlearn.env.factory import make_env
        from sherlearn.errors import ConfigError

        if args.video:
            raise ConfigError("--video needs the simulated pair; drop --video with --robot ros")
        env = make_env(robot="ros", safety=args.safety, time_limit_s=args.episode_time_s,
                       master_uri=args.master_uri)
    try:
        res = record_session(cfg, env=env)
    finally:
        if env is not None:
            env.close()
    log = f"; log {res.log_path}" if res.log_path else ""
    print(f"{len(res.saved)} episode(s) saved this session ({res.discarded} discarded); "
          f"{res.total_episodes} in {cfg.root}{log}")
    return 0
