"""CI smoke training (2 CPUs, a few minutes): record, train bc briefly, evaluate in the env.

    scripted surgeon --sherlearn.record--> dataset --sherlearn train bc--> checkpoint
        --sherlearn eval (barrier mode)--> at least one completed trial; the loss fell
"""

from __future__ import annotations

import json
from pathlib import Path

from _policy_data import record_scripted

from sherlearn.cli import main
from sherlearn.params import SCLERA_LIMIT_N


def test_record_train_bc_evaluate(tmp_path: Path) -> None:
    demos = record_scripted(tmp_path / "demos", [0, 1, 2, 3])
    out = tmp_path / "bc"
    # v0 records no observation.vision: without the simulator's waypoint (--privileged) the
    # policy would not see where the vessels go; 4 episodes: none held out (below 5)
    assert main(["train", "--dataset", str(demos), "--policy", "bc", "--output", str(out),
                 "--steps", "1500", "--seed", "0", "--no-progress", "--privileged"]) == 0
    log = json.loads((out / "train_log.json").read_text())
    assert log["loss_last_20"] < 0.2 * log["loss_first_20"], log

    ev = tmp_path / "eval"
    assert main(["eval", "--policy", str(out), "--episodes", "2", "--seed", "0", "--output",
                 str(ev), "--safety", "barrier", "--workers", "1", "--no-figures",
                 "--time-limit-s", "40"]) == 0
    metrics = json.loads((ev / "metrics.json").read_text())
    assert metrics["episodes"] == 2
    assert sum(e["success"] for e in metrics["per_episode"]) >= 1, metrics["per_episode"]
    assert metrics["arms"]["right"]["sclera_force_max_mN"]["max"] <= 1e3 * SCLERA_LIMIT_N
