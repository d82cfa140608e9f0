"""Crash safety: `sherlearn record` killed with SIGKILL during episode k leaves episodes 0..k-1
loadable by plain lerobot; resume then continues with contiguous indices; the truncated MCAP log
is refused without --salvage and converts with it.

And :func:`sweep`: SIGKILL at random moments of `sherlearn record --resume`, many of them inside
saves. The save hook (``SHERLEARN_TEST_SAVE_TRACE`` / ``_PAUSE_S``, sherlearn.record.files)
writes a line before each step of a save (lerobot's staged writes, the sidecar, each rename)
and pauses there, so a save lasts ~0.3 s; the kill comes a random delay after the start of the
run's first or second save (or at a random moment from the start of the process). After every
kill, plain ``LeRobotDataset`` must load every episode whose save had returned (its "saved" line
is printed), episode_index 0..n-1 and index 0..len-1 contiguous, and earlier episodes'
files unchanged. The runs are forked from a process that has imported everything (as
``python -m sherlearn`` would, 5 s less per kill): each is ``sherlearn.cli.main(["record",
...])`` in a process of its own, killed with SIGKILL. ``benchmarks/record_kill_sweep.py`` runs
a longer sweep.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.errors import DatasetError  # noqa: E402
from sherlearn.record import check_dataset, load_dataset, read_conditions  # noqa: E402
from sherlearn.record.convert import convert_log  # noqa: E402

REPO = "sherlearn/demos"
K = 2  # kill during episode K


def _committed(root: Path) -> int:
    """Episodes info.json counts (its rename is a save's commit point)."""
    try:
        return int(json.loads((root / "meta/info.json").read_text())["total_episodes"])
    except (OSError, ValueError, KeyError):
        return -1


def test_sigkill_mid_episode_then_resume(tmp_path: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, log = tmp_path / "demos", tmp_path / "killed.mcap"
    errlog = open(tmp_path / "stderr.txt", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-m", "sherlearn", "record", "--episodes", "8", "--root", str(root),
         "--episode-time-s", "1.0", "--log", str(log), "--no-progress", "--no-keyboard"],
        env={**os.environ, "HF_HUB_OFFLINE": "1"}, stdout=subprocess.DEVNULL, stderr=errlog)
    deadline = time.monotonic() + 150
    try:
        while _committed(root) < K:
            assert proc.poll() is None, (tmp_path / "stderr.txt").read_text()
            assert time.monotonic() < deadline, "recording too slow"
            time.sleep(0.01)
        # episode K has just begun (its first frames are being simulated): kill it
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        errlog.close()
    k = _committed(root)
    assert k >= K and proc.returncode == -signal.SIGKILL

    ds = LeRobotDataset(REPO, root=root)  # plain lerobot, no repair step
    assert ds.num_episodes == k and len(ds) == 100 * k
    check_dataset(root)
    assert sorted(read_conditions(root)) == list(range(k))

    # the log lost its footer: refused, unless salvaged (the cut-off attempt is skipped)
    with pytest.raises(DatasetError, match="truncated"):
        convert_log(log, tmp_path / "from_log")
    res = convert_log(log, tmp_path / "from_log", salvage=True)
    assert res.truncated and 1 <= len(res.episodes) <= k

    assert cli.main(["record", "--resume", "--episodes", "1", "--root", str(root),
                     "--episode-time-s", "0.5", "--no-log", "--no-progress",
                     "--no-keyboard"]) == 0
    ds = load_dataset(root)
    idx = np.asarray(ds.hf_dataset.with_format("numpy")["episode_index"])
    assert sorted(set(idx.tolist())) == list(range(k + 1))
    conds = read_conditions(root)
    assert [conds[i]["seed"] for i in range(k + 1)] == list(range(k + 1))


# ---------------------------------------------------------------------------- random kills
ZYGOTE = r"""
import json, os, sys, traceback
os.environ["HF_HUB_OFFLINE"] = "1"
from pathlib import Path
from sherlearn import cli
from sherlearn.env.factory import make_env
import sherlearn.robot.runner, sherlearn.record.mcap_log, tqdm
import lerobot.datasets.lerobot_dataset
import numpy as np
env = make_env(time_limit_s=0.1)
env.reset(seed=0)
env.step(np.zeros(12, np.float32))  # the numba kernels are loaded before forking
print("ready", flush=True)
for line in sys.stdin:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        os.environ.update(req["env"])
        fd = os.open(req["out"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        try:
            rc = cli.main(req["argv"])
        except BaseException:
            traceback.print_exc()
            rc = 99
        sys.stdout.flush()
        os._exit(rc)
    print(pid, flush=True)
    print(os.waitpid(pid, 0)[1], flush=True)
"""
PAUSE_S = 0.02  # at each step of a save
RECORD = ["record", "--episode-time-s", "0.1", "--no-log", "--no-progress", "--no-keyboard"]


@dataclass(frozen=True)
class Kill:
    """One kill: where it landed (the last save step traced before it) and what loaded."""

    where: str  # "startup/resume", "inside lerobot's save", "publishing", "between saves"
    step: str  # the last traced step ("" if none)
    loaded: int  # episodes plain lerobot loaded afterwards
    saved: int  # episodes whose save had returned
    tail: bool  # files of an uncommitted episode present (not counted)


def _where(step: str) -> str:
    if not step or step == "settle":
        return "startup/resume"
    if step == "published":
        return "between saves"
    if step.startswith(("publish", "sidecar", "replace")):
        return "publishing"
    return "inside lerobot's save"


class Zygote:
    """A process with everything imported; forks one `sherlearn` command per :meth:`start`."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", ZYGOTE], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True,
                                     env={**os.environ, "HF_HUB_OFFLINE": "1"})
        assert self.proc.stdout is not None and self.proc.stdout.readline().strip() == "ready"

    def start(self, argv: list[str], out: Path, env: dict[str, str]) -> int:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps({"argv": argv, "out": str(out), "env": env}) + "\n")
        self.proc.stdin.flush()
        return int(self.proc.stdout.readline())

    def status(self) -> int:
        assert self.proc.stdout is not None
        return int(self.proc.stdout.readline())

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=30)


def _saved(out: Path) -> set[int]:
    return {int(line.split()[1].rstrip(":")) for line in out.read_text().splitlines()
            if line.startswith("episode ") and ": saved " in line}


def _wait_for(cond: Callable[[], bool], deadline: float, what: Callable[[], str]) -> None:
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what()}"
        time.sleep(0.002)


def _check_loads(root: Path, saved: int, most: int, hashes: dict[str, str]
                 ) -> tuple[int, bool]:
    """Plain lerobot loads ``saved``..``most`` episodes, contiguous; earlier files unchanged."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(REPO, root=root)  # plain lerobot, no repair step
    n = ds.num_episodes
    hf = ds.hf_dataset.with_format("numpy")
    ep = np.asarray(hf["episode_index"])
    idx = np.asarray(hf["index"])
    fi = np.asarray(hf["frame_index"])
    assert saved <= n <= most, (saved, n, most)
    assert len(ds) == int(ds.meta.total_frames) and len(ds) <= len(ep)
    counted = ep[: len(ds)]
    assert sorted(set(counted.tolist())) == list(range(n))
    assert np.all(np.diff(counted) >= 0) and list(idx[: len(ds)]) == list(range(len(ds)))
    for e in range(n):
        assert list(fi[: len(ds)][counted == e]) == list(range(int((counted == e).sum())))
    tail = len(ep) > len(ds)
    if tail:  # an interrupted save's episode: present, not counted, and only that one
        assert set(ep[len(ds):].tolist()) == {n}
    ds[0], ds[len(ds) - 1]  # noqa: B018 - indexing reaches both ends
    for rel in sorted(p.relative_to(root).as_posix() for p in (root / "data").rglob("*.parquet")):
        digest = hashlib.sha256((root / rel).read_bytes()).hexdigest()
        ep_of_file = int(rel.split("file-")[1].split(".")[0])
        if ep_of_file < n:
            assert hashes.setdefault(rel, digest) == digest, f"{rel} changed"
    return n, tail


def _kill_moment(rng: np.random.Generator, trace: Path, t0: float, log: Path) -> None:
    """Sleep until a random moment: 15 % anywhere in the first 3 s of the process, 15 % just
    after a save was published, 70 % at a random step of the run's first or second save (in
    the pause before that step, or a little into it)."""
    def lines() -> list[str]:
        return trace.read_text().splitlines()

    def wait(cond: Callable[[], bool]) -> None:
        _wait_for(cond, t0 + 120, lambda: log.read_text())

    u = rng.random()
    if u < 0.15:
        time.sleep(rng.uniform(0.0, 3.0))
    elif u < 0.3:
        wait(lambda: "published" in lines())
        time.sleep(rng.uniform(0.0, 0.3))
    else:
        nth, step = int(rng.integers(1, 3)), int(rng.integers(0, 12))
        wait(lambda: sum(line.startswith("save episode") for line in lines()) >= nth)
        start = [i for i, line in enumerate(lines()) if line.startswith("save episode")][nth - 1]
        wait(lambda: len(lines()) > start + step)
        time.sleep(rng.uniform(0.0, 1.5 * PAUSE_S))


def sweep(tmp: Path, kills: int, seed: int) -> list[Kill]:
    """``kills`` runs of ``sherlearn record --resume`` on one dataset, each SIGKILLed."""
    rng = np.random.default_rng(seed)
    root, trace = tmp / "demos", tmp / "trace.txt"
    zygote = Zygote()
    out: list[Kill] = []
    hashes: dict[str, str] = {}
    saved: set[int] = set()
    pid, killed = 0, True
    try:
        first = tmp / "run0.txt"
        zygote.start([*RECORD, "--episodes", "1", "--root", str(root)], first, {})
        assert zygote.status() == 0, first.read_text()
        saved |= _saved(first)
        env = {"SHERLEARN_TEST_SAVE_TRACE": str(trace), "SHERLEARN_TEST_SAVE_PAUSE_S": str(PAUSE_S)}
        for i in range(kills):
            trace.write_text("")
            log = tmp / f"run{i + 1}.txt"
            t0 = time.monotonic()
            killed = False
            pid = zygote.start([*RECORD, "--resume", "--episodes", "50", "--root", str(root)],
                               log, env)
            _kill_moment(rng, trace, t0, log)
            os.kill(pid, signal.SIGKILL)
            killed = True
            status = zygote.status()
            assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, \
                log.read_text()
            steps = trace.read_text().splitlines()
            saved |= _saved(log)
            upto = max(saved) + 1
            # at most one commit whose "saved" line the kill cut off, and one interrupted save
            # of the run before completed by this run's resume ("settle")
            most = upto + 1 + ("settle" in steps)
            n, tail = _check_loads(root, upto, most, hashes)
            step = steps[-1] if steps else ""
            out.append(Kill(_where(step), step, n, len(saved), tail))
            saved = set(range(n))  # what is committed counts as saved from now on
    finally:
        if pid and not killed:
            os.kill(pid, signal.SIGKILL)
            zygote.status()
        zygote.close()
    return out


def summary(kills: list[Kill]) -> str:
    where = Counter(k.where for k in kills)
    return (f"{len(kills)} kills: " + ", ".join(f"{n} {w}" for w, n in sorted(where.items()))
            + f"; {sum(k.tail for k in kills)} left an uncommitted episode's files (not counted);"
            f" {sum(k.loaded > k.saved for k in kills)} committed an episode whose 'saved' "
            "line was cut off; every load OK")


def test_sigkill_at_random_moments_many_inside_saves(tmp_path: Path) -> None:
    kills = sweep(tmp_path, 22, seed=18)
    print(summary(kills))
    inside = [k for k in kills if k.where in ("inside lerobot's save", "publishing")]
    assert len(inside) >= 10, summary(kills)
    assert sum(k.where == "publishing" for k in kills) >= 3, summary(kills)
    # a final session completes any interrupted save and goes on with contiguous indices
    assert cli.main([*RECORD, "--resume", "--episodes", "1", "--root",
                     str(tmp_path / "demos")]) == 0
    ds = load_dataset(tmp_path / "demos")
    n = ds.num_episodes
    assert n >= kills[-1].loaded + 1
    idx = np.asarray(ds.hf_dataset.with_format("numpy")["episode_index"])
    assert sorted(set(idx.tolist())) == list(range(n))
    conds = read_conditions(tmp_path / "demos")
    assert [conds[i]["seed"] for i in range(n)] == list(range(n))
