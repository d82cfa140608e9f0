"""``sherlearn teleop``: drive the simulated pair yourself (or watch a simulated surgeon)."""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from sherlearn.commands._args import (
    add_agent_argument,
    add_safety_argument,
    deprecated,
    positive_duration,
    positive_int,
    seed,
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "teleop", help="interactive teleoperation in the MuJoCo viewer with live sclera forces",
        description="Teleoperate the simulated SHER pair (BMAT: device velocity mapped into "
        "each tool frame and scaled by K, then the safety layer) in the MuJoCo viewer: the "
        "microscope's view of the fundus, a side view of the eye and tools, the keys and the "
        "live sclera forces on screen. Keyboard: Enter engages the right arm, arrows and Page Up/Down "
        "move it, Home/End and Insert/Delete turn it; the keypad does the same for the left "
        "arm (Keypad Enter engages it). --agent operator:MODE:POSTURE runs a simulated surgeon "
        "instead of devices.",
    )
    from sherlearn.teleop.devices import DEVICE_NAMES

    devices = (*DEVICE_NAMES, "none")
    who = p.add_mutually_exclusive_group()
    add_agent_argument(who, default="device:RIGHT:LEFT of --right and --left")
    who.add_argument("--operator", default=None, metavar="MODE:POSTURE",
                     help="the older spelling of --agent operator:MODE:POSTURE:SEED (a "
                     "simulated surgeon seeded by --seed), e.g. bmac:standing")
    p.add_argument("--right", default="keyboard", choices=devices,
                   help="device of the right (dominant) arm (default keyboard)")
    p.add_argument("--left", default="keyboard", choices=devices,
                   help="device of the left arm (default keyboard; 'none' holds it)")
    p.add_argument("--listen", default="127.0.0.1:5055",
                   help="HOST:PORT (IPv4) for the network device's authenticated UDP stream "
                   "(default 127.0.0.1:5055, this computer only; 0.0.0.0:PORT: every interface)")
    p.add_argument("--key-file", default=None, metavar="KEYFILE",
                   help="the network stream's shared key, a file readable by you only (chmod "
                   "600); default: the environment variable SHERLEARN_TELEOP_KEY. A key is "
                   "required, on loopback too")
    p.add_argument("--lenient", action="store_true",
                   help="an arm whose device cannot open holds (and says why) instead of failing")
    p.add_argument("--headless", action="store_true",
                   help="no viewer: print the live forces on the terminal")
    p.add_argument("--trials", type=positive_int, default=1, help="trials to run (default 1)")
    p.add_argument("--duration", type=positive_duration, default=float("inf"),
                   help="stop each trial after this many simulated seconds")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first trial (default 0)")
    add_safety_argument(p)
    from sherlearn.env.factory import add_robot_arguments

    add_robot_arguments(p)
    p.set_defaults(func=run)


def _who(args: argparse.Namespace) -> tuple[Any, tuple[str, str] | None]:
    """The agent's config and, for the older ``--operator MODE:POSTURE``, its deprecation."""
    from dataclasses import replace

    from sherlearn.agents import DeviceConfig, OperatorConfig, parse_agent

    net = {"listen": args.listen, "key_file": args.key_file, "strict": not args.lenient}
    if args.operator:
        mode, _, posture = args.operator.partition(":")
        surgeon = OperatorConfig(mode, posture or "sitting", surgeon_seed=args.seed)
        return surgeon, ("--operator", f"--agent {surgeon.spec()}")
    if args.agent is None:
        return DeviceConfig(args.right, args.left, **net), None
    agent = parse_agent(args.agent)
    return (replace(agent, **net) if isinstance(agent, DeviceConfig) else agent), None


def _key_help(agent: Any) -> tuple[str, str]:
    from sherlearn.agents import DeviceConfig
    from sherlearn.teleop.viewer import key_help

    if not isinstance(agent, DeviceConfig):
        return key_help((), operator=agent.spec().removeprefix("operator:"))
    arms = {"right": agent.right, "left": agent.left}
    return key_help([a for a, d in arms.items() if d == "keyboard"],
                    {a: d for a, d in arms.items() if d != "keyboard"})


def _check(args: argparse.Namespace, agent: Any) -> None:
    """Refuse what cannot run, before the scene loads (one line each)."""
    from sherlearn.agents import DeviceConfig, OperatorConfig
    from sherlearn.errors import ConfigError
    from sherlearn.teleop.devices.auth import parse_listen

    parse_listen(args.listen)  # a bad --listen or no key: one line, before the scene loads
    devices = isinstance(agent, DeviceConfig)
    if devices and "network" in (agent.right, agent.left):
        agent.network_options()
    if args.robot != "sim":
        if not args.headless:
            raise ConfigError("the viewer shows the simulated pair only: add --headless to "
                              f"teleoperate --robot {args.robot}")
        if isinstance(agent, OperatorConfig):
            raise ConfigError(f"--agent {agent.spec()} (a simulated surgeon) drives the "
                              "simulated pair only")
    if devices and args.headless and "keyboard" in (agent.right, agent.left):
        raise ConfigError("the keyboard device reads keys from the viewer: drop --headless "
                          "or choose --right/--left network, spacemouse, gamepad or phantom")


def _teleoperate(args: argparse.Namespace, agent_config: Any, env: Any) -> dict[str, Any]:
    """The agent and how the session runs it: before_step, realtime, status, keyboard."""
    from sherlearn.agents import DeviceConfig, make_agent

    policy = make_agent(agent_config, seed=args.seed, control_dt_s=env.control_dt_s)
    if not isinstance(agent_config, DeviceConfig):
        before = getattr(policy, "before_step", None)
        return {"policy": policy, "before_step": before if callable(before) else None,
                "realtime": not args.headless, "status": None, "keyboard": None}
    policy.open()
    keyboard = next((d for d in policy.devices.values()
                     if getattr(d, "name", "") == "keyboard"), None)
    return {"policy": policy, "before_step": None, "realtime": True,
            "status": lambda: policy.status, "keyboard": keyboard}


def run(args: argparse.Namespace) -> int:
    if not args.headless:  # the side view's offscreen context, beside the window's (GLFW)
        os.environ.setdefault("MUJOCO_GL", "egl")  # read when mujoco is first imported
    agent, note = _who(args)
    _check(args, agent)
    from sherlearn.env.factory import make_env
    from sherlearn.teleop.session import require_display

    if not args.headless:
        require_display()
    if note is not None:
        deprecated("teleop", *note)
    env = make_env(robot=args.robot, safety=args.safety, master_uri=args.master_uri)
    drive: dict[str, Any] = {"policy": None}
    try:
        drive = _teleoperate(args, agent, env)
        if args.headless:
            _session(args, env, drive)
            return 0
        _with_viewer(args, agent, env, drive)
        return 0
    finally:
        close = getattr(drive["policy"], "close", None)
        if callable(close):
            close()
        env.close()


def _session(args: argparse.Namespace, env: Any, drive: dict[str, Any],
             viewer: Any = None) -> None:
    from sherlearn.teleop.session import run_session

    run_session(env, drive["policy"], before_step=drive["before_step"], viewer=viewer,
                realtime=drive["realtime"], seed=args.seed, trials=args.trials,
                duration_s=args.duration, status=drive["status"])


def _with_viewer(args: argparse.Namespace, agent: Any, env: Any, drive: dict[str, Any]) -> None:
    from sherlearn.teleop.devices import DeviceError
    from sherlearn.teleop.viewer import TeleopViewer

    try:
        viewer = TeleopViewer.open(env.sim.model, env.sim.data, _key_help(agent),
                                   key_callback=getattr(drive["keyboard"], "on_key", None))
    except Exception as err:  # noqa: BLE001 - GLFW reports a missing display its own way
        raise DeviceError(f"the MuJoCo viewer could not open a window: {err}") from None
    with viewer:
        _session(args, env, drive, viewer)
    # let the viewer's render thread wind down before the interpreter does: without it the
    # process segfaulted at exit in 2 of 5 runs under Xvfb (mujoco 4.0.1, bare viewer too)
    time.sleep(0.3)
