"""The microscope camera through ROS: frame rate and latency from the stand-in to ``RosPair.render``.

    .venv/bin/python benchmarks/ros_camera.py [--seconds 10] [--hz 25] [--size 128x128] [--version v1]

Starts a roscore and ``sherlearn standin --duration`` (its own process, as on the real path),
then a client RosPair that observes at 100 Hz and calls ``render("microscope", H, W)`` every
4th tick, as the environment's vision step would. Prints:

- frames received and their rate at the client, the largest gap between frames;
- latency from a frame's stamp (the stand-in's wall clock when it captured the state) to its
  arrival in the client's callback: the offscreen render on the stand-in's camera thread plus
  the sensor_msgs/Image transport over loopback TCP;
- the cost of a ``render()`` call at the client (the newest frame, resized nearest when the
  asked size differs);
- the stand-in's own line: control ticks run (100 Hz asked), frames rendered and dropped
  (renderer busy when the next was due).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--hz", type=float, default=25.0, help="the stand-in's camera rate")
    ap.add_argument("--size", default="128x128", help="the stand-in's frame size HxW")
    ap.add_argument("--render-size", default="", help="the size render() asks (default: --size)")
    ap.add_argument("--version", default="v1", choices=("v0", "v1"), help="the stand-in's task")
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("SHERLEARN_ROS_STALE_AFTER_S", "0.3")  # a loaded shared machine
    os.environ.setdefault("SHERLEARN_ROS_MASTER_TIMEOUT_S", "2.0")
    from sherlearn.robot.ros.auth import KEY_FILE_ENV, new_key_file
    from sherlearn.robot.ros.node import RosCore

    with RosCore() as core, tempfile.TemporaryDirectory() as tmp:
        os.environ[KEY_FILE_ENV] = str(new_key_file(Path(tmp) / "command.key"))
        log = Path(tmp) / "standin.log"
        with open(log, "w") as out:
            standin = subprocess.Popen(
                [sys.executable, "-m", "sherlearn", "standin", "--master-uri", core.uri,
                 "--camera-hz", str(args.hz), "--camera-size", args.size, "--version",
                 args.version, "--duration",
                 str(args.seconds + 8.0)], env={**core.env, **os.environ}, stdout=out,
                stderr=subprocess.STDOUT)
            try:
                size = args.render_size or args.size
                h, w = (int(x) for x in size.lower().split("x"))
                run(core.uri, args.seconds, h, w)
            finally:
                standin.wait(timeout=args.seconds + 30)
        print(*[ln for ln in log.read_text().splitlines() if "ticks" in ln], sep="\n")


def run(uri: str, seconds: float, height: int, width: int) -> None:
    from sherlearn.robot.ros import camera
    from sherlearn.robot.ros.backend import RosPair

    pair = RosPair(master_uri=uri, connect_timeout_s=30.0)
    try:
        pair.render("microscope", height, width)  # the first frame has come
        feed = pair.camera
        assert feed is not None
        feed.arrivals.clear()
        feed.latency.clear()
        cost: list[float] = []
        end = time.monotonic() + seconds
        tick = 0
        while time.monotonic() < end:
            pair.observe()
            tick += 1
            if tick % 4 == 0:
                t0 = time.perf_counter()
                pair.render("microscope", height, width)
                cost.append(time.perf_counter() - t0)
        c = np.asarray(cost) * 1e3
        print(f"client: {camera.summary(feed.stats())}")
        print(f"client: render({height}x{width}) call p50 {np.percentile(c, 50):.3f} ms, p99 "
              f"{np.percentile(c, 99):.3f} ms over {c.size} calls")
    finally:
        pair.close()


if __name__ == "__main__":
    main()
