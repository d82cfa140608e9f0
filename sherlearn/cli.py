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

from sherlearn.errors import SherlearnError

COMMANDS = ("demo", "record", "convert", "train", "eval", "report", "study", "import", "teleop",
            "standin")

DESCRIPTION = """\
sherlearn: learning from demonstration on a bimanual Steady-Hand Eye Robot pair
(SHER 2.1 right/dominant, SHER 2.0 left), with the paper's adaptive sclera force control
and a joint-limit optimizer in the loop of every action, human or learned.

With no subcommand it runs the demo: the scripted surgeon on the simulated pair.

Typical workflow:
  sherlearn record --episodes 50 --root data/demos     # record demonstrations
  sherlearn train --dataset data/demos --policy bc --output runs/bc
  sherlearn eval --policy runs/bc --episodes 50 --output runs/bc-eval
  sherlearn report runs/bc-eval --output runs/report
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sherlearn", description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        modname = "import_" if name == "import" else name
        try:
            mod = importlib.import_module(f"sherlearn.commands.{modname}")
        except ModuleNotFoundError as err:
            if err.name == f"sherlearn.commands.{modname}":
                continue  # that subcommand is not part of this build
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in ("-h", "--help")):
        argv = ["demo", *argv]  # no subcommand: the demo, with its flags
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except SherlearnError as err:
        print(f"sherlearn {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sherlearn {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
