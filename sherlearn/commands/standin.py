"""``sherlearn standin``: the MuJoCo pair as a ROS node on the real robots' topics."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from sherlearn.commands._args import nonnegative_float, positive_duration, seed
from sherlearn.params import CONTROL_RATE_HZ

VERSIONS = ("v0", "v1")
"""The simulated tasks (sherlearn.env.factory.VERSIONS; not imported here: the CLI starts fast)."""


def image_size(text: str) -> tuple[int, int]:
    """An argparse type: ``HEIGHTxWIDTH`` in pixels, e.g. ``128x128``."""
    parts = text.lower().split("x")
    try:
        h, w = (int(p, 10) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 128x128, got {text!r}"
                                         ) from None
    if not (0 < h <= 4096 and 0 < w <= 4096):
        raise argparse.ArgumentTypeError(f"image size {text!r}: both sides 1 .. 4096 px")
    return h, w


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "standin", help="run the MuJoCo SHER pair as a ROS 1 node on the real robots' topics",
        description="Stand in for the real SHER pair: a ROS node that runs the simulated pair "
        "in real time, takes the body-velocity commands of the JHU robots and publishes joint "
        "states, tool poses and FBG forces, and the microscope camera (sensor_msgs/Image, rgb8, "
        "on /microscope/image_raw), so `--robot ros` runs against a real roscore.",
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
    p.add_argument("--version", choices=VERSIONS, default="v0",
                   help="the simulated task: v0 (the paper's phantom, default) or v1 (the "
                   "surgical plant, generated vessel layouts)")
    p.add_argument("--camera-hz", type=nonnegative_float, default=25.0,
                   help="microscope frames per second, rendered offscreen (MUJOCO_GL=egl), a "
                   "whole number of 10 ms ticks apart, while a client subscribes (default 25; 0: "
                   "no camera)")
    p.add_argument("--camera-size", type=image_size, default=(128, 128), metavar="HxW",
                   help="size of the microscope frames in pixels (default 128x128; the client "
                   "resizes to what its vision step asks)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen camera; before mujoco is imported
    from sherlearn.env.standin import StandIn
    from sherlearn.robot.ros.config import RosPairConfig

    cfg = RosPairConfig(**({"master_uri": args.master_uri} if args.master_uri else {}),
                        key_file=args.key_file or "")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    node = StandIn(cfg, seed=args.seed, version=args.version, camera_hz=args.camera_hz,
                   camera_size=args.camera_size)
    camera = (f"; camera {cfg.camera_topic} {node.camera_size[0]}x{node.camera_size[1]} at "
              f"{CONTROL_RATE_HZ / node.camera_every:g} Hz" if node.camera is not None
              else "; no camera")
    print(f"sherlearn standin: simulating the SHER pair ({args.version}) on {cfg.master_uri} "
          f"(right: {cfg.topics['right'].pose}, left: {cfg.topics['left'].pose}){camera}",
          flush=True)
    try:
        ticks = node.spin(args.duration)
    finally:
        node.close()
    cam = node.camera
    frames = f", {cam.frames} camera frames ({cam.dropped} dropped: renderer busy)" if cam else ""
    print(f"sherlearn standin: {ticks} ticks, {node.commands_received} commands received"
          f"{frames}", flush=True)
    for gate in node.gates.values():
        print(f"sherlearn standin: {gate.summary()}", flush=True)
    return 0
