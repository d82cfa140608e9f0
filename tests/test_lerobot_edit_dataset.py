"""Episode conditions survive lerobot's own edit tools: `lerobot-edit-dataset` (lerobot's CLI,
a subprocess, offline) deletes, splits and merges a tiny sherlearn recording, and
`sherlearn report` still gives each episode its condition (mode, posture, operator, safety
mode, seed) and its success. Datasets recorded before the condition column (conditions only in
meta/sherlearn.json) still report theirs."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.report.sources import CONDITION_COLUMN, load_inputs  # noqa: E402

KEYS = ("mode", "posture", "operator", "safety", "seed")
REPO = "sherlearn/demos"
EDIT = Path(sys.executable).with_name("lerobot-edit-dataset")


def _edit(*args: str) -> None:
    proc = subprocess.run([str(EDIT), *args], env={**os.environ, "HF_HUB_OFFLINE": "1"},
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]


def _seen(root: Path) -> list[tuple[Any, ...]]:
    """What the report sees, per episode in order: the condition keys and success."""
    eps = sorted(load_inputs([root]), key=lambda e: e.index)
    return [tuple(e.condition.get(k) for k in KEYS) + (e.metrics.get("success"),) for e in eps]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[Any, ...]]]:
    """Four episodes in three conditions: one whole scripted trial (a success), then
    short ones (failures) under other modes, postures, operators and safety modes."""
    from sherlearn.record.session import Controls, RecordConfig, record_session
    from sherlearn.teleop.operators import make_operator
    from sherlearn.teleop.scripted import ScriptedSurgeon

    root = tmp_path_factory.mktemp("edit") / "demos"
    sessions = [dict(episodes=1, seed=10),
                dict(episodes=2, seed=20, mode="bmac", posture="standing",
                     operator="simulated", safety="paper", episode_time_s=0.3, resume=True),
                dict(episodes=1, seed=30, posture="standing", safety="off",
                     episode_time_s=0.2, resume=True)]
    for kw in sessions:
        cfg = RecordConfig(root=root, fps=10, progress=False, log=False, **kw)
        agent = make_operator(cfg.mode, cfg.posture, seed=cfg.seed) \
            if cfg.operator == "simulated" else ScriptedSurgeon()
        record_session(cfg, agent, controls=Controls(keyboard=False))
    seen = _seen(root)
    assert seen == [("bmat", "sitting", "scripted", "barrier", 10, True),
                    ("bmac", "standing", "simulated", "paper", 21, False),
                    ("bmac", "standing", "simulated", "paper", 22, False),
                    ("bmat", "standing", "scripted", "off", 33, False)]
    return root, seen


def test_delete_split_merge_keep_conditions_and_success(
        recorded: tuple[Path, list[tuple[Any, ...]]], tmp_path: Path) -> None:
    root, seen = recorded
    _edit("--repo_id", REPO, "--root", str(root), "--new_repo_id", "t/deleted",
          "--new_root", str(tmp_path / "deleted"), "--operation.type", "delete_episodes",
          "--operation.episode_indices", "[1]")
    assert not (tmp_path / "deleted" / "meta" / "sherlearn.json").exists()  # lerobot drops it
    assert _seen(tmp_path / "deleted") == [seen[0], seen[2], seen[3]]

    _edit("--repo_id", REPO, "--root", str(root), "--new_root", str(tmp_path / "split"),
          "--operation.type", "split", "--operation.splits", '{"a": [0, 2], "b": [1, 3]}')
    split = {p.name: p for p in (tmp_path / "split").iterdir()}
    assert _seen(split["a"]) == [seen[0], seen[2]]
    assert _seen(split["b"]) == [seen[1], seen[3]]

    _edit("--new_repo_id", "t/merged", "--new_root", str(tmp_path / "merged"),
          "--operation.type", "merge", "--operation.repo_ids", "['t/b', 't/a']",
          "--operation.roots", f"['{split['b']}', '{split['a']}']")
    assert _seen(tmp_path / "merged") == [seen[1], seen[3], seen[0], seen[2]]

    out = tmp_path / "report"
    assert cli.main(["report", str(tmp_path / "deleted"), "--output", str(out)]) == 0
    conds = json.loads((out / "report.json").read_text())["conditions"]
    assert not any(k.startswith("dataset=") for k in conds), sorted(conds)
    by = {k: v["success_rate"] for k, v in conds.items()}
    assert by == {"sitting bmat safety=barrier operator=scripted": 1.0,
                  "standing bmac safety=paper operator=simulated": 0.0,
                  "standing bmat safety=off operator=scripted": 0.0}, by


def test_a_dataset_recorded_before_the_column_reads_its_sidecar(
        recorded: tuple[Path, list[tuple[Any, ...]]], tmp_path: Path) -> None:
    """The condition column dropped from the data and info.json (as before it existed):
    meta/sherlearn.json still gives every episode its condition; where both exist, the
    column (what lerobot's tools keep) wins."""
    import pyarrow.parquet as pq

    root, seen = recorded
    old = tmp_path / "old"
    shutil.copytree(root, old)
    for f in (old / "data").glob("**/*.parquet"):
        t = pq.read_table(f)
        pq.write_table(t.drop_columns([CONDITION_COLUMN]), f)
    info = json.loads((old / "meta" / "info.json").read_text())
    del info["features"][CONDITION_COLUMN]
    (old / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    assert _seen(old) == seen

    side = old / "meta" / "sherlearn.json"
    doc = json.loads(side.read_text())
    doc["conditions"]["0"]["mode"] = "from the sidecar"
    side.write_text(json.dumps(doc))
    assert _seen(old)[0][0] == "from the sidecar"
    both = tmp_path / "both"
    shutil.copytree(root, both)
    shutil.copy(side, both / "meta" / "sherlearn.json")
    assert _seen(both) == seen
