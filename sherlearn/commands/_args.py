"""What every subcommand checks before it starts work: argparse types and output folders.

A bad value is refused while the command line is parsed (argparse ``type=``), and an output
that exists or cannot be written is refused before anything is imported, simulated or
written, so a refusal leaves nothing behind. Both end in one line and exit code 2
(``sherlearn/cli.py``).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from sherlearn.errors import ConfigError

SEED_MAX = 2**32 - 1
"""Seeds are handed to numpy's legacy RandomState too, which takes 0 .. 2**32 - 1."""
PROBE = ".sherlearn-write-check-"
"""Prefix of the empty file that tries a folder for writing (removed at once)."""


def _int(text: str) -> int:
    try:
        return int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if math.isnan(value):
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    return value


def int_at_least(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]``."""
    def parse(text: str) -> int:
        value = _int(text)
        if value < low or (high is not None and value > high):
            bound = f"between {low} and {high}" if high is not None else f">= {low}"
            raise argparse.ArgumentTypeError(f"must be an integer {bound}, got {text!r}")
        return value

    parse.__name__ = f"int>={low}"
    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)
seed = int_at_least(0, SEED_MAX)


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = _float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def positive_duration(text: str) -> float:
    """An argparse type: a number of seconds > 0; ``inf`` means no limit."""
    value = _float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0 (or inf), got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    value = _float(text)
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


# ------------------------------------------------------------------------------ output checks
def check_writable(path: Path, flag: str) -> None:
    """Refuse ``path`` unless it (a file or folder to create) could be written: its nearest
    existing ancestor must be a folder we can create files in. Nothing is left behind."""
    probe = Path(os.path.abspath(path))
    while not probe.exists():
        probe = probe.parent
    if probe == Path(os.path.abspath(path)):
        return
    if not probe.is_dir():
        raise ConfigError(f"{flag} {path}: {probe} is a file, not a folder; choose another "
                          f"{flag}")
    try:  # os.access says yes to root on a read-only mount or /proc: try it
        fd, name = tempfile.mkstemp(dir=probe, prefix=PROBE)
    except OSError as err:
        raise ConfigError(f"{flag} {path}: cannot write in {probe} ({err.strerror}); choose "
                          f"another {flag}") from None
    os.close(fd)
    os.unlink(name)


def check_output_folder(path: Path, flag: str, *, force: bool = False,
                        hint: str | None = "--force to overwrite it") -> None:
    """Refuse an output folder that holds anything (unless ``force``) or cannot be written;
    ``hint``: the flag that would allow it (None: there is none)."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{flag} {path} is a file, not a folder; choose another {flag}")
    if path.is_dir():
        if not force and any(not f.name.startswith(PROBE) for f in path.iterdir()):
            allow = f"pass {hint}, or " if hint else ""
            raise ConfigError(f"{flag} {path} already exists and is not empty; {allow}choose "
                              f"another {flag}")
        try:
            fd, name = tempfile.mkstemp(dir=path, prefix=PROBE)
        except OSError as err:
            raise ConfigError(f"{flag} {path}: cannot write in it ({err.strerror}); choose "
                              f"another {flag}") from None
        os.close(fd)
        os.unlink(name)
        return
    check_writable(path, flag)


def check_new_file(path: Path, flag: str) -> None:
    """Refuse an output file that exists or could not be created."""
    if path.exists():
        raise ConfigError(f"{flag} {path} already exists; choose a new file")
    check_writable(path, flag)


def check_input(path: Path, what: str, *, folder: bool | None = None) -> None:
    """Refuse an input path that does not exist (or is not a folder/file as asked)."""
    if not path.exists():
        raise ConfigError(f"{what} {path} does not exist")
    if folder is True and not path.is_dir():
        raise ConfigError(f"{what} {path} is a file; give a folder")
    if folder is False and path.is_dir():
        raise ConfigError(f"{what} {path} is a folder; give a file")


# ------------------------------------------------------------------- shared flags of who drives
def add_safety_argument(parser: argparse.ArgumentParser, default: str = "barrier",
                        what: str = "") -> None:
    """``--safety``, its choices from :class:`sherlearn.safety.SafetyMode`."""
    from sherlearn.safety import SafetyMode

    parser.add_argument("--safety", default=default, choices=SafetyMode.names(),
                        help=f"safety-layer mode (default {default}{what})")


def add_agent_argument(parser: argparse.ArgumentParser | argparse._MutuallyExclusiveGroup,
                       default: str | None = None) -> None:
    """``--agent SPEC``: who drives, one spelling for record, eval, teleop and study; the
    spellings in its help come from the registry (sherlearn.agents). The flag's value stays
    None when it is not given (``default`` is what the command then uses, for the help)."""
    from sherlearn.agents import agent_choices

    tail = f" (default {default})" if default else ""
    parser.add_argument("--agent", default=None, metavar="SPEC",
                        help=f"who drives: {agent_choices()}{tail}")


def deprecated(command: str, old: str, new: str) -> None:
    """One line on stderr: ``old`` is an older spelling of ``new``."""
    import sys

    print(f"sherlearn {command}: {old} is deprecated; use {new}", file=sys.stderr)


# -------------------------------------------------------------------------- the task version
def add_version_argument(parser: argparse.ArgumentParser, default: str = "v1") -> None:
    """``--version v0|v1``, the simulated task (the choices of ``sherlearn.env.factory``);
    :func:`resolve_version` gives its value (``default`` on the simulated pair)."""
    from sherlearn.env.factory import VERSIONS

    parser.add_argument("--version", choices=VERSIONS, default=None,
                        help=f"the task: v0 (the paper's phantom) or v1 (the surgical port and "
                        f"orbit, generated vessel layouts, the microscope's view) (default "
                        f"{default}; with --robot ros the real pair's own task, v0)")


def resolve_version(args: argparse.Namespace, default: str = "v1") -> str:
    """``--version``, or ``default`` (v0 with ``--robot ros``); v1 with ``--robot ros`` is
    refused (a simulated world)."""
    ros = getattr(args, "robot", "sim") == "ros"
    if args.version == "v1" and ros:
        raise ConfigError("--version v1 is a simulated world; drop it with --robot ros")
    return str(args.version or ("v0" if ros else default))
