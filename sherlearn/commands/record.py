"""``sherlearn record``: record sessions into a LeRobot dataset, with a full-rate MCAP log."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sherlearn.commands._args import (
    add_agent_argument,
    add_safety_argument,
    add_version_argument,
    check_input,
    check_new_file,
    check_output_folder,
    check_writable,
    deprecated,
    nonnegative_float,
    positive_float,
    positive_int,
    resolve_version,
    seed,
)
from sherlearn.params import CONTROL_RATE_HZ

DEFAULT_AGENT = "expert"
"""Who drives by default: the human-like expert (sherlearn.teleop.expert), issue 16."""
VIDEO_FPS = 25
"""The dataset's (and so the microscope video's) fps with ``--video`` unless ``--fps``."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "record", help="record episodes into a LeRobot v3.0 dataset (+ a full-rate MCAP log)",
        description="Record episodes on the simulated SHER pair (default: the human-like "
        "expert in the surgical world v1, BMAT, sitting) with the safety layer in the loop, "
        "into a LeRobot v3.0 dataset that stores the nominal command as `action` and the "
        "safety layer's decision as `safety.*` (and `observation.vision`, the microscope "
        "detector's output, where the world runs its vision step: v1), plus a full-rate MCAP "
        "log beside it. Keys when a terminal is attached: "
        "right arrow = end the episode early (saved), left arrow = re-record it, esc = stop. "
        "Ctrl-C discards only the episode in progress.",
    )
    from sherlearn.env.factory import add_robot_arguments

    add_robot_arguments(p)
    add_version_argument(p, default="v1")
    p.add_argument("--episodes", type=positive_int, default=1, help="episodes to save (default 1)")
    p.add_argument("--root", type=Path, required=True, help="dataset folder")
    p.add_argument("--repo-id", default="sherlearn/demos",
                   help="dataset repo id (a label offline; default sherlearn/demos)")
    p.add_argument("--fps", type=positive_int, default=None,
                   help=f"dataset fps; must divide the {CONTROL_RATE_HZ} Hz control rate "
                   f"(default {CONTROL_RATE_HZ}; {VIDEO_FPS} with --video: the microscope "
                   "video's rate, the dataset's too; with --resume the dataset's)")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of episode 0; episode i uses seed+i (default 0)")
    add_safety_argument(p)
    _who_arguments(p)
    _session_arguments(p)
    p.set_defaults(func=run)


def _who_arguments(p: argparse.ArgumentParser) -> None:
    """--agent (or the older --operator), and the condition's --mode and --posture."""
    from sherlearn.teleop.operators import MODES, POSTURES

    p.add_argument("--mode", default=MODES[0], choices=MODES,
                   help=f"bimanual teleoperation or cooperative, recorded with each episode "
                   f"(default {MODES[0]}; an operator agent sets its own)")
    p.add_argument("--posture", default=POSTURES[0], choices=POSTURES,
                   help=f"operator posture, recorded with each episode (default {POSTURES[0]}; "
                   "an operator agent sets its own)")
    who = p.add_mutually_exclusive_group()
    add_agent_argument(who, default=f"{DEFAULT_AGENT}, the human-like demonstrator; scripted: "
                       "the v0 datasets' surgeon")
    who.add_argument("--operator", default=None, metavar="NAME",
                     help="the older spelling of --agent: scripted, simulated (the simulated "
                     "surgeon of --mode and --posture, seeded by --seed), another registered "
                     "name, or package.module:factory")


def _session_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--resume", action="store_true",
                   help="append to the dataset at --root (fps, features, robot type must match)")
    p.add_argument("--episode-time-s", type=positive_float, default=None,
                   help="longest episode in seconds (default 60 on v0, 120 on v1)")
    p.add_argument("--reset-time-s", type=nonnegative_float, default=0.0,
                   help="reset phase between episodes in seconds (default 0)")
    p.add_argument("--video", action="store_true",
                   help="also record observation.images.microscope, a lerobot video feature "
                   f"at the dataset's fps (default {VIDEO_FPS}) (MUJOCO_GL=egl)")
    p.add_argument("--video-size", type=positive_int, nargs=2, default=None,
                   metavar=("H", "W"), help="microscope image size in pixels (default: the "
                   "vision step's frames, 128 128 on v1, stored as they are; 96 96 on v0)")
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


def _check(args: argparse.Namespace) -> None:
    """Refuse what would fail once the dataset is created, before anything is written."""
    if args.resume:
        check_input(args.root, "--resume: the dataset folder --root", folder=True)
    else:
        check_output_folder(args.root, "--root", hint="--resume to append to it")
    if args.log is not None and not args.no_log:
        check_new_file(args.log, "--log")
    resolve_version(args)  # v1 with --robot ros: refuse it here


@dataclass(frozen=True)
class Who:
    """Who drives: the agent's config, the label recorded with each episode (``operator``),
    the condition's mode and posture, and the deprecation line of an older spelling."""

    agent: Any
    label: str
    mode: str
    posture: str
    note: tuple[str, str] | None = None


def _who(args: argparse.Namespace) -> Who:
    """``--agent SPEC``, or the older ``--operator NAME`` (``simulated``: the surgeon of
    --mode and --posture, seeded by --seed), or the scripted surgeon."""
    from sherlearn.agents import OperatorConfig, agent_choices, parse_agent
    from sherlearn.errors import ConfigError

    if args.agent is not None:
        agent = parse_agent(args.agent)
        if isinstance(agent, OperatorConfig):
            return Who(agent, agent.spec(), agent.mode, agent.posture)
        return Who(agent, args.agent, args.mode, args.posture)
    if args.operator is None:
        return Who(parse_agent(DEFAULT_AGENT), DEFAULT_AGENT, args.mode, args.posture)
    if args.operator == "simulated":
        agent = OperatorConfig(args.mode, args.posture, surgeon_seed=args.seed)
        return Who(agent, "simulated", args.mode, args.posture,
                   ("--operator simulated --mode/--posture", f"--agent {agent.spec()}"))
    try:
        agent = parse_agent(args.operator)
    except ConfigError:
        raise ConfigError(f"unknown --operator {args.operator!r}; choose one of: "
                          f"{agent_choices()}, or simulated") from None
    return Who(agent, args.operator, args.mode, args.posture,
               ("--operator", f"--agent {args.operator}"))


def _robot_env(args: argparse.Namespace, agent: Any) -> Any:
    """The real pair for --robot ros (its vision step on when the agent is a checkpoint that
    reads observation.vision); None: record_session makes the simulated one."""
    if args.robot != "ros":
        return None
    from sherlearn.agents.builtin import needs_vision
    from sherlearn.env.factory import make_env
    from sherlearn.errors import ConfigError

    if args.video:
        raise ConfigError("--video needs the simulated pair; drop --video with --robot ros")
    return make_env(robot="ros", safety=args.safety, time_limit_s=args.episode_time_s,
                    master_uri=args.master_uri, vision=needs_vision(agent) or None)


def _default_fps(args: argparse.Namespace) -> int:
    """--fps unless given: the resumed dataset's, else 25 with --video, else the control rate."""
    if args.resume:
        from sherlearn.errors import DatasetError
        from sherlearn.record.sidecar import read_info

        try:
            return int(read_info(args.root)["fps"])
        except (DatasetError, TypeError, ValueError):
            pass  # a damaged dataset: the resume's own integrity check says what and how to repair
    return VIDEO_FPS if args.video else CONTROL_RATE_HZ


def _pair(size: list[int] | None) -> tuple[int, int] | None:
    return None if size is None else (int(size[0]), int(size[1]))


def run(args: argparse.Namespace) -> int:
    from sherlearn.agents import make_agent
    from sherlearn.params import CONTROL_DT_S
    from sherlearn.record.session import RecordConfig, record_session

    _check(args)
    who = _who(args)
    from sherlearn.agents.builtin import check_deployable

    check_deployable(who.agent, args.robot)  # no simulator's waypoint on the real pair
    fps = args.fps or _default_fps(args)
    cfg = RecordConfig(
        root=args.root, repo_id=args.repo_id, episodes=args.episodes, fps=fps,
        version=resolve_version(args), seed=args.seed, safety=args.safety, mode=who.mode,
        posture=who.posture,
        operator=who.label, resume=args.resume, episode_time_s=args.episode_time_s,
        reset_time_s=args.reset_time_s, video=args.video, video_size=_pair(args.video_size),
        log=not args.no_log, log_path=args.log, keyboard=False if args.no_keyboard else None,
        progress=not args.no_progress, checkpoint_every=args.checkpoint_every,
    )
    cfg.stride(CONTROL_RATE_HZ)  # --fps must divide the control rate: refuse it
    if cfg.log and cfg.log_path is None:
        check_writable(cfg.default_log_path(), "--log (default beside --root)")
    env = _robot_env(args, who.agent)
    try:
        agent = make_agent(who.agent, seed=cfg.seed,
                           control_dt_s=CONTROL_DT_S if env is None else env.control_dt_s,
                           mode=who.mode, posture=who.posture)
        if who.note is not None:
            deprecated("record", *who.note)
        res = record_session(cfg, agent, env=env)
    finally:
        if env is not None:
            env.close()
    log = f"; log {res.log_path}" if res.log_path else ""
    print(f"{len(res.saved)} episode(s) saved this session ({res.discarded} discarded); "
          f"{res.total_episodes} in {cfg.root}{log}")
    return 0
