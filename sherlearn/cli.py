"""The ``sherlearn`` command line. It picks a subcommand and fills its config; no logic here.

Each subcommand lives in ``sherlearn/commands/<name>.py`` with ``register(subparsers)``; the
handler it sets returns an exit code. Errors of sherlearn's own (``SherlearnError``) end in a
one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Any, NoReturn

from sherlearn.errors import SherlearnError

COMMANDS = ("demo", "record", "convert", "train", "eval", "report", "study", "import", "teleop",
            "standin", "repair", "view", "calibrate")

DESCRIPTION = """\
sherlearn: learning from demonstration on a bimanual Steady-Hand Eye Robot pair
(SHER 2.1 right/dominant, SHER 2.0 left), with the paper's adaptive sclera force control
and a joint-limit optimizer in the loop of every action, human or learned.

With no subcommand it runs the demo: the scripted surgeon on the simulated pair.

Typical workflow:
  sherlearn record --episodes 50 --root data/demos     # record demonstrations
  sherlearn train --dataset data/demos --policy bc --output runs/bc
  sherlearn eval --agent runs/bc --episodes 50 --output runs/bc-eval
  sherlearn report runs/bc-eval --output runs/report
"""


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the error and where to look), exit code 2.
    Subcommand parsers are made by ``add_parser`` with the parent's class, so they are too."""

    commands: dict[str, argparse.ArgumentParser]
    """The subcommands' parsers, by name (set by :func:`build_parser`)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # no abbreviations: `--key SECRET` must not be read as `--key-file SECRET` (and echoed)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see `{self.prog} --help`)\n")


def one_line(message: object) -> str:
    """``message`` with its line breaks and runs of blanks folded into single spaces."""
    return " ".join(str(message).split())


def build_parser() -> Parser:
    parser = Parser(
        prog="sherlearn", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        modname = "import_" if name == "import" else name
        importlib.import_module(f"sherlearn.commands.{modname}").register(sub)
    parser.commands = dict(sub.choices)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "teleop":  # teleop's window picks its own GL (GLFW)
        # offscreen rendering (v1's microscope vision step, --video, --render) on a headless
        # machine; read when mujoco is first imported, so before any command module loads
        os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["demo", *argv]  # no subcommand: the demo, with its flags
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # said by the subcommand's parser, which names its own --help
            parser.commands.get(args.command, parser).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as done:  # --help (0) or a usage error (2), already printed
        return done.code if isinstance(done.code, int) else 2
    try:
        return int(args.func(args) or 0)
    except SherlearnError as err:
        print(f"sherlearn {args.command}: error: {one_line(err)}", file=sys.stderr)
        return 2
    except OSError as err:  # a file or folder that cannot be read or written
        if os.environ.get("SHERLEARN_TRACEBACK"):
            raise
        where = f": {err.filename}" if err.filename else ""
        print(f"sherlearn {args.command}: error: {one_line(err.strerror or err)}{where} "
              "(SHERLEARN_TRACEBACK=1 shows where)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sherlearn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
