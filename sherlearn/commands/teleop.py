"""``sherlearn teleop``: drive the simulated pair yourself (or watch a simulated surgeon)."""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

DEVICES = ("keyboard", "spacemouse", "gamepad", "phantom", "network", "none")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "teleop", help="interactive teleoperation in the MuJoCo viewer with live sclera forces",
        description="Teleoperate the simulated SHER pair (BMAT: device velocity mapped into "
        "each tool frame and scaled by K, then the safety layer) in the MuJoCo viewer: the "
        "microscope's view of the fundus, a side view of the eye and tools, the keys and the "
        "live sclera forces on screen. Keyboard: Enter engages the right arm, arrows and Page Up/Down "
        "move it, Home/End and Insert/Delete turn it; the keypad does the same for the left "
        "arm (Keypad Enter engages it). --operator runs a simulated surgeon instead of devices.",
    )
    p.add_argument("--right", default="keyboard", choices=DEVICES,
                   help="device of the right (dominant) arm (default keyboard)")
    p.add_argument("--left", default="keyboard", choices=DEVICES,
                   help="device of the left arm (default keyboard; 'none' holds it)")
    p.add_argument("--listen", default="127.0.0.1:5055",
                   help="HOST:PORT (IPv4) for the network device's authenticated UDP stream "
                   "(default 127.0.0.1:5055, this computer only; 0.0.0.0:PORT: every interface)")
    p.add_argument("--key-file", default=None, metavar="KEYFILE",
                   help="the network stream's shared key, a file readable by you only (chmod "
                   "600); default: the environment variable SHERLEARN_TELEOP_KEY. A key is "
                   "required, on loopback too")
    p.add_argument("--operator", default=None, metavar="MODE:POSTURE",
                   help="a simulated surgeon instead of devices, e.g. bmac:standing")
    p.add_argument("--lenient", action="store_true",
                   help="an arm whose device cannot open holds (and says why) instead of failing")
    p.add_argument("--headless", action="store_true",
                   help="no viewer: print the live forces on the terminal")
    from sherlearn.commands._args import positive_duration, positive_int, seed

    p.add_argument("--trials", type=positive_int, default=1, help="trials to run (default 1)")
    p.add_argument("--duration", type=positive_duration, default=float("inf"),
                   help="stop each trial after this many simulated seconds")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first trial (default 0)")
    p.add_argument("--safety", default="barrier", choices=["barrier", "paper", "off"],
                   help="safety-layer mode (default barrier)")
    try:
        from sherlearn.env.factory import add_robot_arguments
    except ImportError:  # a build without the ROS backend: the simulated pair only
        pass
    else:
        add_robot_arguments(p)
    p.set_defaults(func=run)


def _devices(args: argparse.Namespace) -> tuple[dict[str, object], object | None]:
    from sherlearn.teleop.devices import make_device

    shared: dict[str, object] = {}
    devices: dict[str, object] = {}
    for arm in ("right", "left"):
        name = getattr(args, arm)
        if name == "none":
            continue
        if name in ("keyboard", "gamepad", "network"):  # one device drives both arms
            if name not in shared:
                kw: dict[str, Any] = {}
                if name == "network":
                    kw = _network_options(args)
                shared[name] = make_device(name, **kw)
            devices[arm] = shared[name]
        else:
            devices[arm] = make_device(name, arm=arm)
    return devices, shared.get("keyboard")


def _key_help(args: argparse.Namespace) -> tuple[str, str]:
    from sherlearn.teleop.viewer import key_help

    if args.operator:
        return key_help((), operator=args.operator)
    arms = {arm: getattr(args, arm) for arm in ("right", "left")}
    return key_help([a for a, d in arms.items() if d == "keyboard"],
                    {a: d for a, d in arms.items() if d != "keyboard"})


def _network_options(args: argparse.Namespace) -> dict[str, Any]:
    """--listen and the shared key of the network device; ConfigError says what is wrong."""
    from sherlearn.teleop.devices.auth import listener_key, parse_listen

    host, port = parse_listen(args.listen)
    return {"host": host, "port": port, "key": listener_key(host, port, args.key_file)}


def run(args: argparse.Namespace) -> int:
    if not args.headless:  # the side view's offscreen context, beside the window's (GLFW)
        os.environ.setdefault("MUJOCO_GL", "egl")  # read when mujoco is first imported
    from sherlearn.teleop.devices.auth import parse_listen

    parse_listen(args.listen)  # a bad --listen or no key: one line, before the scene loads
    if "network" in (args.right, args.left) and not args.operator:
        _network_options(args)
    import gymnasium as gym

    import sherlearn.env  # noqa: F401 - registers the environment
    from sherlearn.errors import ConfigError
    from sherlearn.teleop.devices import DeviceError, DeviceTeleop
    from sherlearn.teleop.operators import make_operator
    from sherlearn.teleop.session import require_display, run_session

    if args.trials < 1:
        raise ConfigError("--trials must be >= 1")
    robot = getattr(args, "robot", "sim")
    if robot != "sim":
        if not args.headless:
            raise ConfigError("the viewer shows the simulated pair only: add --headless to "
                              f"teleoperate --robot {robot}")
        if args.operator:
            raise ConfigError("--operator (a simulated surgeon) drives the simulated pair only")
    if not args.headless:
        require_display()
    env: Any
    if robot == "sim":
        env = gym.make("sherlearn/VesselFollowing-v0", safety=args.safety).unwrapped
    else:
        from sherlearn.env.factory import make_env

        env = make_env(robot=robot, safety=args.safety, master_uri=args.master_uri)
    keyboard = None
    status = None
    policy: Any
    if args.operator:
        mode, _, posture = args.operator.partition(":")
        policy = make_operator(mode, posture or "sitting", seed=args.seed)
        before_step = policy.before_step
        realtime = not args.headless
    else:
        devices, keyboard = _devices(args)
        if keyboard is not None and args.headless:
            raise ConfigError("the keyboard device reads keys from the viewer: drop --headless "
                              "or choose --right/--left network, spacemouse, gamepad or phantom")
        policy = DeviceTeleop(devices, strict=not args.lenient)  # type: ignore[arg-type]
        policy.open()
        before_step, realtime = None, True
        status = lambda: policy.status  # noqa: E731
    try:
        if args.headless:
            run_session(env, policy, before_step=before_step, realtime=realtime, seed=args.seed,
                        trials=args.trials, duration_s=args.duration, status=status)
            return 0
        from sherlearn.teleop.viewer import TeleopViewer

        try:
            viewer = TeleopViewer.open(env.sim.model, env.sim.data, _key_help(args),
                                       key_callback=getattr(keyboard, "on_key", None))
        except Exception as err:  # noqa: BLE001 - GLFW reports a missing display its own way
            raise DeviceError(f"the MuJoCo viewer could not open a window: {err}") from None
        with viewer:
            run_session(env, policy, before_step=before_step, viewer=viewer, realtime=realtime,
                        seed=args.seed, trials=args.trials, duration_s=args.duration,
                        status=status)
        # let the viewer's render thread wind down before the interpreter does: without it the
        # process segfaulted at exit in 2 of 5 runs under Xvfb (mujoco 4.0.1, bare viewer too)
        time.sleep(0.3)
        return 0
    finally:
        close = getattr(policy, "close", None)
        if callable(close):
            close()
        env.close()
