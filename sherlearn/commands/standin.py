"""``sherlearn standin``: the MuJoCo pair as a ROS node on the real robots' topics."""

from __future__ import annotations

import argparse
import signal
import sys

from sherlearn.commands._args import positive_duration, seed


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "standin", help="run the MuJoCo SHER pair as a ROS 1 node on the real robots' topics",
        description="Stand in for the real SHER pair: a ROS node that runs the simulated pair "
        "in real time, takes the body-velocity commands of the JHU robots and publishes joint "
        "states, tool poses and FBG forces, so `--robot ros` runs against a real roscore.",
    )
    p.add_argument("--master-uri", default=None,
                   help="ROS master (default $ROS_MASTER_URI or http://127.0.0.1:11311)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first trial (default 0)")
    p.add_argument("--key-file", default=None,
                   help="the command key shared with the client (default $SHERLEARN_ROS_KEY_FILE "
                   "or ~/.config/sherlearn/ros_command.key; made when missing); the stand-in "
                   "obeys only commands signed with it")
    p.add_argument("--duration", type=positive_duration, default=None,
                   help="stop after this many seconds (default: run until interrupted)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sherlearn.env.standin import StandIn
    from sherlearn.robot.ros.config import RosPairConfig

    cfg = RosPairConfig(**({"master_uri": args.master_uri} if args.master_uri else {}),
                        key_file=args.key_file or "")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    node = StandIn(cfg, seed=args.seed)
    print(f"sherlearn standin: simulating the SHER pair on {cfg.master_uri} "
          f"(right: {cfg.topics['right'].pose}, left: {cfg.topics['left'].pose})", flush=True)
    ticks = node.spin(args.duration)
    print(f"sherlearn standin: {ticks} ticks, {node.commands_received} commands received",
          flush=True)
    for gate in node.gates.values():
        print(f"sherlearn standin: {gate.summary()}", flush=True)
    return 0
