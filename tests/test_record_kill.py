"""Crash safety: `sherlearn record` killed with SIGKILL during episode k leaves episodes 0..k-1
loadable by plain lerobot; resume then continues with contiguous indices; the truncated MCAP log
is refused without --salvage and converts with it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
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
    try:
        return int(json.loads((root / "meta/sherlearn.json").read_text())["commit"]
                   ["total_episodes"])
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
