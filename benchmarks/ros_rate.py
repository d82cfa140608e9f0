"""Command rate and latency of the ROS backend against the stand-in, on a real roscore.

    .venv/bin/python benchmarks/ros_rate.py [--seconds 10]

Prints: the achieved command rate and period jitter (absolute 10 ms deadlines), the latency
from an observation to the command computed from it (policy + safety layer + publish), and the
one-way transport latency publish -> subscriber callback over loopback TCP (a subscriber in the
same process on the signed command topic, matched in order), beside rospy.Rate's achieved rate
measured in the same run (the peer DESIGN.md section 7 says drops ticks once behind), and what
signing a command costs (HMAC-SHA256, sherlearn.robot.ros.auth).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    # the stand-in's node stalls past 100 ms now and then on a loaded shared machine
    os.environ.setdefault("SHERLEARN_ROS_STALE_AFTER_S", "0.3")
    import tempfile
    from pathlib import Path

    from sherlearn.robot.ros.auth import KEY_FILE_ENV, new_key_file
    from sherlearn.robot.ros.node import RosCore

    with RosCore() as core, tempfile.TemporaryDirectory() as tmp:
        os.environ[KEY_FILE_ENV] = str(new_key_file(Path(tmp) / "command.key"))
        standin = subprocess.Popen([sys.executable, "-m", "sherlearn", "standin", "--master-uri",
                                    core.uri], env={**core.env, **os.environ},
                                   stdout=subprocess.DEVNULL)
        try:
            run(core.uri, args.seconds)
        finally:
            standin.terminate()
            standin.wait(timeout=10)


def run(uri: str, seconds: float) -> None:
    from sherlearn.env.factory import make_env
    from sherlearn.params import CONTROL_RATE_HZ
    from sherlearn.robot.ros import auth, msgs
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env(robot="ros", time_limit_s=seconds, master_uri=uri, ros={"connect_timeout_s": 30})
    pair = env.backend
    rospy = pair._rospy
    recv: list[float] = []
    topic = auth.signed_topic(pair.config.topics["right"].linear_cmd)
    sub = rospy.Subscriber(topic, msgs.msg_class(auth.SIGNED_TYPE),
                           lambda _m: recv.append(time.monotonic() - pair._t0), tcp_nodelay=True,
                           queue_size=1000)
    sent: list[float] = []
    publish = pair._publish

    def timed(twists: dict[str, np.ndarray]) -> None:  # every publish, zeros included
        sent.append(time.monotonic() - pair._t0)
        publish(twists)

    pair._publish = timed
    time.sleep(1.0)  # let the loopback subscription connect
    policy = ScriptedSurgeon()
    obs, _ = env.reset(seed=0)
    time.sleep(0.1)
    sent.clear()
    recv.clear()
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(policy(obs))
        done = term or trunc
    time.sleep(0.2)
    s = pair.stats()
    n = min(len(sent), len(recv))
    one_way = (np.asarray(recv[:n]) - np.asarray(sent[:n])) * 1e3 if n else np.zeros(0)
    # peer: rospy.Rate at the control rate, doing nothing, same process and time span
    rate = rospy.Rate(CONTROL_RATE_HZ)
    t0, ticks = time.monotonic(), 0
    while time.monotonic() - t0 < min(seconds, 5.0):
        rate.sleep()
        ticks += 1
    peer_hz = ticks / (time.monotonic() - t0)
    signer, cls, tw = pair._signers["right"], msgs.msg_class(auth.SIGNED_TYPE), np.ones(6)
    t0 = time.perf_counter()
    for _ in range(10_000):
        signer.sign(tw, cls())
    sign_us = (time.perf_counter() - t0) / 10_000 * 1e6
    sub.unregister()
    env.close()
    rospy.signal_shutdown("benchmark done")
    print(f"command rate: {s['rate_hz']:.2f} Hz over {int(s['commands'])} commands "
          f"(period p50 {s['period_p50_ms']:.2f} ms, p99 {s['period_p99_ms']:.2f} ms, max "
          f"{s['period_max_ms']:.1f} ms, {int(s['late_ticks'])} late ticks); "
          f"peer rospy.Rate({CONTROL_RATE_HZ}): {peer_hz:.2f} Hz")
    print(f"command rate [Hz]: ours={s['rate_hz']:.2f} peer={peer_hz:.2f} "
          f"ratio={s['rate_hz'] / peer_hz:.3f}  [absolute deadlines vs rospy.Rate({CONTROL_RATE_HZ})]")
    print(f"observation -> command: p50 {s['latency_p50_ms']:.2f} ms, p99 "
          f"{s['latency_p99_ms']:.2f} ms")
    print(f"signing one command (HMAC-SHA256 + TwistStamped): {sign_us:.1f} us")
    if one_way.size:
        print(f"publish -> callback (loopback TCP, tcp_nodelay): p50 "
              f"{np.percentile(one_way, 50):.2f} ms, p99 {np.percentile(one_way, 99):.2f} ms "
              f"({n} messages matched, {len(sent)} sent, {len(recv)} received)")


if __name__ == "__main__":
    main()
