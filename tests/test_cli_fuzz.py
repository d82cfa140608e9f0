"""Bad input to every subcommand: one line on stderr, exit code 2, nothing written, no traceback.

Each case runs ``sherlearn.cli.main(argv)`` in-process, in a scratch folder that holds the
inputs the cases point at (an output folder that already holds a file, a file where a folder is
expected, a checkpoint whose training state is a planted pickle, a YAML file that does not
parse, ...). After each case the folder's tree must be exactly as before: a refusal writes
nothing, and a pickle that was unpickled would have written its marker file. A sample runs as
real processes too, so what reaches the terminal is checked, not only what ``main`` prints.

Two sources of cases: a table of named bad inputs (each with the word its message must hold)
and every numeric flag of every subcommand crossed with values of the wrong kind (zero,
negative, NaN, not a number); hypothesis draws more of the latter.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sherlearn.cli import COMMANDS, main

REPO = Path(__file__).resolve().parents[1]
MARKER = "UNPICKLED"
"""A planted pickle writes this file when it is unpickled (it never may be)."""
PROC = "/proc/sherlearn-fuzz"
"""Nothing can be created below /proc, not even by root (os.access says yes to root there)."""


class _Plant:
    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (MARKER, "w"))


def _populate(root: Path) -> None:
    """The inputs the cases point at, all relative to the scratch folder."""
    (root / "taken").mkdir()
    (root / "taken" / "old.txt").write_text("results of an earlier run\n")
    (root / "afile").write_text("a file, where a folder is expected\n")
    (root / "old.mcap").write_text("not a log either\n")
    (root / "dataset").mkdir()  # a folder; refused flags stop before anyone reads it
    (root / "logs").mkdir()
    (root / "session.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 8)  # truncated at once
    pickled = pickle.dumps(_Plant())
    config = {"format": "sherlearn-policy", "version": 1, "kind": "bc", "features": {}}
    for name, weights, state in (("ckpt_pickled_state", None, pickled),
                                 ("ckpt_pickled_weights", pickled, None)):
        from safetensors.numpy import save

        (root / name).mkdir()
        (root / name / "config.json").write_text(json.dumps(config))
        (root / name / "model.safetensors").write_bytes(weights or save({}))
        (root / name / "training_state.safetensors").write_bytes(state or save({}))
        (root / name / "training_state.json").write_text("{}")
    (root / "ckpt_other_kind").mkdir()
    (root / "ckpt_other_kind" / "config.json").write_text(json.dumps({**config, "kind": "act"}))
    (root / "ckpt_other_kind" / "model.safetensors").write_bytes(b"")
    (root / "ckpt_junk_config").mkdir()
    (root / "ckpt_junk_config" / "config.json").write_text("[1, 2")
    (root / "badeval").mkdir()
    (root / "badeval" / "metrics.json").write_text('{"per_episode": [')
    (root / "bad.yaml").write_text("features:\n  observation.state: [a, b\n  action: c\n")
    (root / "tabs.yaml").write_text("features:\n\tx: 1\n")
    (root / "list.yaml").write_text("- just\n- a list\n")
    (root / "intkeys.yaml").write_text("1: one\n2: two\n")
    (root / "bad.json").write_text('{"features": {"x": }}')
    (root / "armslist.yaml").write_text("arms: [right, left]\n")
    (root / "armint.yaml").write_text("arms:\n  right: 5\n")


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*"))}


@dataclass
class Outcome:
    rc: object
    out: str
    err: str
    crash: str  # a traceback, if main raised


@contextlib.contextmanager
def _cwd(path: Path) -> Iterator[None]:
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def _run(argv: list[str], cwd: Path) -> Outcome:
    out, err, crash = io.StringIO(), io.StringIO(), ""
    rc: object = None
    with _cwd(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(argv))
        except BaseException as exc:  # noqa: BLE001 - a SystemExit counts as a failure too
            crash = "".join(traceback.format_exception(exc))
    return Outcome(rc, out.getvalue(), err.getvalue(), crash)


@pytest.fixture(scope="module")
def workspace() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="sherlearn-fuzz-") as tmp:
        root = Path(tmp)
        _populate(root)
        yield root


def assert_refused(workspace: Path, argv: list[str], needle: str) -> str:
    """``argv`` ends in exit 2 with one line on stderr naming ``needle``, and writes nothing."""
    before = _tree(workspace)
    got = _run(argv, workspace)
    changed = _restore(workspace, before)
    assert not got.crash, f"{argv}: raised\n{got.crash}"
    assert "Traceback" not in got.err, f"{argv}: traceback on stderr\n{got.err}"
    lines = got.err.splitlines()
    assert got.rc == 2, f"{argv}: exit {got.rc}, stderr {got.err!r}"
    assert len(lines) == 1, f"{argv}: {len(lines)} lines on stderr:\n{got.err}"
    command = "demo" if argv[0].startswith("-") else argv[0] if argv[0] in COMMANDS else None
    prefix = f"sherlearn {command}: error: " if command else "sherlearn"
    assert lines[0].startswith(prefix), f"{argv}: {lines[0]!r}"
    assert needle in lines[0], f"{argv}: {needle!r} not in {lines[0]!r}"
    assert not changed, f"{argv}: wrote or changed {changed}"
    assert not Path(PROC).exists()
    return lines[0]


def _restore(root: Path, before: dict[str, tuple[int, int]]) -> list[str]:
    """What a case wrote or changed under ``root``; new entries are removed, so one case's
    leftovers do not fail the next (a changed input stays changed: the next case sees it)."""
    after = _tree(root)
    changed = sorted(k for k in after if before.get(k) != after[k])
    for k in sorted(set(after) - set(before), reverse=True):
        p = root / k
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        elif p.exists() or p.is_symlink():
            p.unlink()
    return changed


# --------------------------------------------------------------------------------- the table
# Each command with valid, cheap flags: a case adds or overrides one flag, so the only thing
# wrong with it is that flag (argparse keeps the last of a repeated flag, after checking each).
BASE: dict[str, list[str]] = {
    "demo": ["demo", "--episodes", "1", "--output", "new/demo"],
    "record": ["record", "--root", "new/ds", "--episodes", "1", "--episode-time-s", "0.05",
               "--no-keyboard", "--no-progress", "--no-log"],
    "convert": ["convert", "session.mcap", "--root", "new/ds"],
    "train": ["train", "--policy", "bc", "--dataset", "dataset", "--output", "new/run",
              "--steps", "1", "--no-progress"],
    "eval": ["eval", "--policy", "scripted", "--episodes", "1", "--output", "new/ev",
             "--workers", "1", "--time-limit-s", "0.05", "--no-figures"],
    "report": ["report", "taken", "--output", "new/rep"],
    "study": ["study", "--output", "new/st", "--days", "1", "--trials-per-day", "1",
              "--conditions", "sitting_BMAT", "--workers", "1", "--time-limit-s", "0.05"],
    "import": ["import", "logs", "--root", "new/ds"],
    "teleop": ["teleop", "--headless", "--operator", "bmat:sitting", "--duration", "0.05"],
    "standin": ["standin", "--duration", "0.05"],
}

TABLE: list[tuple[list[str], str]] = [
    # the tracebacks
    ([*BASE["record"], "--seed", "-5"], "--seed"),
    ([*BASE["record"], "--root", "afile/ds"], "--root"),
    ([*BASE["record"], "--root", f"{PROC}/ds"], "--root"),
    (["record", "--root", "new/ds", "--episodes", "1", "--log", "afile/s.mcap"], "--log"),
    (["record", "--root", "new/ds", "--episodes", "1", "--log", f"{PROC}/s.mcap"], "--log"),
    ([*BASE["demo"], "--output", "afile/demo"], "--output"),
    ([*BASE["demo"], "--output", f"{PROC}/demo"], "--output"),
    ([*BASE["import"], "--fps", "0"], "--fps"),
    (["teleop", "--right", "network", "--left", "none", "--headless", "--listen",
      "127.0.0.1:99999"], "--listen"),
    ([*BASE["train"], "--resume", "--output", "ckpt_pickled_state"], "safetensors"),
    ([*BASE["train"], "--resume", "--output", "ckpt_pickled_weights"], "safetensors"),
    # the silent passes: an existing output is not overwritten, 0 is not a default
    ([*BASE["train"], "--output", "taken"], "--force"),
    ([*BASE["train"], "--output", "ckpt_pickled_state"], "--resume"),
    ([*BASE["eval"], "--output", "taken"], "--force"),
    ([*BASE["train"], "--batch-size", "0"], "--batch-size"),
    ([*BASE["report"], "--output", "taken"], "--force"),
    ([*BASE["demo"], "--output", "taken"], "--force"),
    ([*BASE["study"], "--output", "taken"], "--force"),
    ([*BASE["record"], "--root", "taken"], "--resume"),
    ([*BASE["convert"], "--root", "taken"], "--resume"),
    ([*BASE["import"], "--root", "taken"], "--resume"),
    # record
    ([*BASE["record"], "--root", "afile"], "--root"),
    ([*BASE["record"], "--root", "missing", "--resume"], "--root"),
    ([*BASE["record"], "--fps", "30"], "--fps"),
    ([*BASE["record"], "--operator", "nobody"], "--operator"),
    (["record", "--root", "new/ds", "--episodes", "1", "--log", "old.mcap"], "--log"),
    ([*BASE["record"], "--video-size", "0", "240"], "--video-size"),
    ([*BASE["record"], "--video-size", "240"], "--video-size"),
    ([*BASE["record"], "--mode", "solo"], "--mode"),
    ([*BASE["record"], "--robot", "moon"], "--robot"),
    ([*BASE["record"], "--video", "--robot", "ros"], "--video"),
    (["record"], "--root"),
    # demo
    ([*BASE["demo"], "--safety", "maybe"], "--safety"),
    ([*BASE["demo"], "--output", "afile"], "--output"),
    (["--episodes", "1", "--bogus"], "--bogus"),
    (["nosuchcommand"], "nosuchcommand"),
    # import
    (["import"], "PATH"),
    (["import", "logs"], "--root"),
    (["import", "missing", "--root", "new/ds"], "missing"),
    ([*BASE["import"], "--column-map", "bad.yaml"], "bad.yaml:3:"),
    ([*BASE["import"], "--column-map", "tabs.yaml"], "tabs.yaml:2:"),
    ([*BASE["import"], "--column-map", "list.yaml"], "features"),
    ([*BASE["import"], "--column-map", "intkeys.yaml"], "features"),
    ([*BASE["import"], "--column-map", "bad.json"], "bad.json:1:"),
    ([*BASE["import"], "--topic-map", "bad.yaml"], "bad.yaml:3:"),
    ([*BASE["import"], "--topic-map", "list.yaml"], "arms"),
    ([*BASE["import"], "--topic-map", "intkeys.yaml"], "unknown keys"),
    ([*BASE["import"], "--topic-map", "armslist.yaml"], "arms"),
    ([*BASE["import"], "--topic-map", "armint.yaml"], "arms.right"),
    ([*BASE["import"], "--column-map", "nosuch.yaml"], "--column-map"),
    ([*BASE["import"], "--root", "new/ds", "--resume"], "--root"),
    # convert
    (["convert", "missing.mcap", "--root", "new/ds"], "missing.mcap"),
    (["convert", "logs", "--root", "new/ds"], "logs"),
    ([*BASE["convert"], "--root", "afile/ds"], "--root"),
    ([*BASE["convert"], "--resume", "--root", "missing"], "--root"),
    (["convert", "session.mcap"], "--root"),
    # train
    ([*BASE["train"], "--resume", "--output", "new/none"], "no checkpoint"),
    ([*BASE["train"], "--resume", "--output", "taken"], "no checkpoint"),
    ([*BASE["train"], "--resume", "--output", "ckpt_other_kind"], "'act'"),
    ([*BASE["train"], "--resume", "--output", "ckpt_junk_config"], "not valid JSON"),
    ([*BASE["train"], "--resume", "--force", "--output", "ckpt_pickled_state"], "--force"),
    ([*BASE["train"], "--output", "afile/run"], "--output"),
    ([*BASE["train"], "--output", f"{PROC}/run"], "--output"),
    (["train", "--policy", "bc", "--output", "new/run"], "--dataset"),
    ([*BASE["train"], "--dataset", "missing"], "--dataset"),
    ([*BASE["train"], "--policy", "gpt"], "--policy"),
    ([*BASE["train"], "--schedule", "wavy"], "--schedule"),
    (["train", "--policy", "bc"], "--output"),
    # eval
    ([*BASE["eval"], "--output", "afile/ev"], "--output"),
    ([*BASE["eval"], "--output", f"{PROC}/ev"], "--output"),
    ([*BASE["eval"], "--record", "taken"], "--record"),
    ([*BASE["eval"], "--record", "afile/rec"], "--record"),
    ([*BASE["eval"], "--record", "new/ev"], "--record"),
    ([*BASE["eval"], "--render", "--robot", "ros"], "--render"),
    ([*BASE["eval"], "--policy", "telepathy"], "telepathy"),
    ([*BASE["eval"], "--policy", "missing/ckpt"], "no such folder"),
    ([*BASE["eval"], "--policy", "ckpt_junk_config"], "not valid JSON"),
    ([*BASE["eval"], "--policy", "operator:bmat:lying"], "operator:"),
    ([*BASE["eval"], "--policy", "ckpt_pickled_weights"], "ckpt_pickled_weights"),
    (["eval", "--policy", "scripted"], "--output"),
    # report
    (["report", "missing", "--output", "new/rep"], "missing"),
    (["report", "afile", "--output", "new/rep"], "afile"),
    (["report", "badeval", "--output", "new/rep"], "metrics.json"),
    (["report", "logs", "--output", "new/rep"], "neither an eval output"),
    ([*BASE["report"], "--output", "afile/rep"], "--output"),
    (["report", "--output", "new/rep"], "INPUT"),
    # study
    ([*BASE["study"], "--conditions", "kneeling_BMAT"], "sitting_BMAC"),
    ([*BASE["study"], "--output", "afile/st"], "--output"),
    ([*BASE["study"], "--safety", "none"], "--safety"),
    # teleop
    ([*BASE["teleop"], "--right", "telepathy"], "--right"),
    ([*BASE["teleop"], "--operator", "bmat:lying"], "lying"),
    ([*BASE["teleop"], "--listen", "127.0.0.1:99999", "--right", "network"], "--listen"),
    ([*BASE["teleop"], "--listen", "nowhere", "--right", "network"], "--listen"),
    # standin
    (["standin", "--master-uri"], "--master-uri"),
]

# numeric flags: (command, flag, kind)
NUMERIC: list[tuple[str, str, str]] = [
    ("demo", "--episodes", "count"), ("demo", "--seed", "seed"),
    ("record", "--episodes", "count"), ("record", "--fps", "count"),
    ("record", "--seed", "seed"), ("record", "--episode-time-s", "seconds"),
    ("record", "--reset-time-s", "nonneg_seconds"), ("record", "--checkpoint-every", "count"),
    ("convert", "--fps", "count"),
    ("train", "--steps", "count"), ("train", "--seed", "seed"),
    ("train", "--batch-size", "count"), ("train", "--lr", "seconds"),
    ("train", "--chunk", "count"), ("train", "--n-action-steps", "count"),
    ("train", "--temporal-ensemble", "nonneg_seconds"), ("train", "--fps", "count"),
    ("train", "--save-every", "nonneg_count"), ("train", "--episode-s", "seconds"),
    ("train", "--warm-start-steps", "nonneg_count"), ("train", "--threads", "count"),
    ("eval", "--episodes", "count"), ("eval", "--seed", "seed"),
    ("eval", "--workers", "count"), ("eval", "--time-limit-s", "seconds"),
    ("study", "--days", "count"), ("study", "--trials-per-day", "count"),
    ("study", "--seed", "seed"), ("study", "--workers", "count"),
    ("study", "--time-limit-s", "seconds"),
    ("import", "--fps", "count"),
    ("teleop", "--trials", "count"), ("teleop", "--duration", "duration"),
    ("teleop", "--seed", "seed"),
    ("standin", "--seed", "seed"), ("standin", "--duration", "duration"),
]
BAD_VALUES: dict[str, list[str]] = {
    "count": ["0", "-1", "2.5", "ten", "", "1e3"],
    "nonneg_count": ["-1", "-10", "0.5", "x"],
    "seed": ["-5", "-1", "1.5", "abc", str(2**32), "9" * 30],
    "seconds": ["0", "-1", "nan", "inf", "-inf", "x"],
    "nonneg_seconds": ["-0.5", "nan", "inf", "x"],
    "duration": ["0", "-1", "nan", "-inf", "x"],
}
GENERATED: list[tuple[list[str], str]] = [
    ([*BASE[cmd], f"{flag}={value}"], flag)
    for cmd, flag, kind in NUMERIC for value in BAD_VALUES[kind]
]


def _repair_cases() -> list[tuple[list[str], str]]:
    """``sherlearn repair`` (another engineer's) once it is registered: a missing dataset."""
    from sherlearn.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    if "repair" not in sub.choices:  # type: ignore[operator]
        return []
    return [(["repair"], "--root"), (["repair", "--root", "missing"], "missing"),
            (["repair", "--root", "afile"], "afile"), (["repair", "--root", "taken"], "taken"),
            (["repair", "--root", "logs", "--dry-run"], "logs"),
            (["repair", "--root", "badeval"], "badeval"), (["repair", "--root", "taken", "--rot", "x"], "--rot")]


VIEW_CASES: list[tuple[list[str], str]] = [
    (["view"], "--root"), (["view", "--root", "missing"], "missing"),
    (["view", "--root", "afile"], "afile"), (["view", "--root", "taken"], "taken"),
    (["view", "--root", "dataset", "--save", "new/rrd"], "dataset"),
    (["view", "--root", "dataset", "--episode", "-1"], "--episode"),
    (["view", "--root", "dataset", "--batch-size", "0"], "--batch-size"),
]
"""``sherlearn view`` (lerobot's viewer with the forces; tests/test_lerobot_viz.py)."""

CALIBRATE_CASES: list[tuple[list[str], str]] = [
    (["calibrate", "--trials", "0"], "--trials"), (["calibrate", "--paper-trials", "-1"],
                                                   "--paper-trials"),
    (["calibrate", "--plant", "v9"], "--plant"), (["calibrate", "--seed", "-3"], "--seed"),
    (["calibrate", "--set", "nope=1", "--skip-paper"], "--set"),
]
"""``sherlearn calibrate`` (tests/test_calibration.py)."""

CASES = TABLE + GENERATED + _repair_cases() + VIEW_CASES + CALIBRATE_CASES


def test_there_are_enough_cases() -> None:
    assert len(CASES) >= 200
    assert {argv[0] for argv, _ in CASES if argv[0] in COMMANDS} >= set(COMMANDS) - {"repair"}


def _case_id(argv: list[str]) -> str:
    """The command and what the case adds to its BASE flags."""
    base = BASE.get(argv[0], [])
    if base and argv[:len(base)] == base:
        return f"{argv[0]} + {' '.join(argv[len(base):])}"
    return " ".join(argv) or "(none)"


@pytest.mark.parametrize("argv,needle", CASES, ids=[_case_id(a) for a, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(workspace: Path, argv: list[str],
                                                         needle: str) -> None:
    assert_refused(workspace, argv, needle)


FLAGS_BY_KIND = {kind: [(c, f) for c, f, k in NUMERIC if k == kind] for kind in BAD_VALUES}


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_drawn_bad_numbers_are_refused(workspace: Path, data: st.DataObject) -> None:
    kind = data.draw(st.sampled_from(["count", "seed", "seconds"]))
    cmd, flag = data.draw(st.sampled_from(FLAGS_BY_KIND[kind]))
    if kind == "count":
        bad = st.integers(max_value=0).map(str)
    elif kind == "seed":
        bad = st.one_of(st.integers(max_value=-1), st.integers(min_value=2**32)).map(str)
    else:
        bad = st.one_of(st.floats(max_value=0.0), st.just("nan"), st.just("inf")).map(str)
    words = st.text(st.characters(codec="ascii", exclude_characters="\0"), min_size=1).filter(
        lambda t: not _is_number(t))
    value = data.draw(st.one_of(bad, words))
    assert_refused(workspace, [*BASE[cmd], f"{flag}={value}"], flag)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_help_still_works(workspace: Path) -> None:
    for cmd in COMMANDS:
        got = _run([cmd, "--help"], workspace)
        if got.rc == 2 and "invalid choice" in got.err:
            continue  # not part of this build
        assert got.rc == 0 and not got.err and not got.crash, (cmd, got)
        assert got.out.startswith(f"usage: sherlearn {cmd}")


SAMPLE = [
    ([*BASE["record"], "--seed", "-5"], "--seed"),
    ([*BASE["train"], "--resume", "--output", "ckpt_pickled_state"], "safetensors"),
    ([*BASE["import"], "--column-map", "bad.yaml"], "bad.yaml:3:"),
    ([*BASE["eval"], "--output", "taken"], "--force"),
    (["nosuchcommand"], "invalid choice"),
]


@pytest.mark.parametrize("argv,needle", SAMPLE, ids=[a[0] for a, _ in SAMPLE])
def test_as_a_real_process(workspace: Path, argv: list[str], needle: str) -> None:
    """What the terminal sees: nothing a library prints at import or exit, nothing else."""
    before = _tree(workspace)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "sherlearn.cli", *argv], cwd=workspace,
                          env=env, capture_output=True, text=True, timeout=120)
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and needle in lines[0], proc.stderr
    assert _tree(workspace) == before


def test_an_os_error_is_one_line(workspace: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The safety net behind the checks: an OSError that gets past them (a disk that fills,
    a folder whose permissions change mid-run) is one line naming the file, exit 2."""
    import sherlearn.report

    def refuse(*_args: object, **_kw: object) -> None:
        raise PermissionError(13, "Permission denied", "new/rep/report.md")

    monkeypatch.setattr(sherlearn.report, "report_from_paths", refuse)
    line = assert_refused(workspace, ["report", "logs", "--output", "new/rep"], "new/rep/report.md")
    assert "Permission denied" in line


def test_flags_are_never_abbreviated(workspace: Path) -> None:
    """`--key SECRET` is not read as `--key-file SECRET`: an abbreviated flag is an unknown
    flag (argparse's allow_abbrev off for every parser)."""
    assert_refused(workspace, ["teleop", "--key", "0123456789abcdef0123"], "unrecognized")
    assert_refused(workspace, ["train", "--datas", "x", "--policy", "bc", "--output", "o"],
                   "unrecognized")
