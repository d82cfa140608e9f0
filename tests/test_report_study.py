"""``sherlearn study``: the paper's conditions in silico (tiny), then the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sherlearn import evaluate
from sherlearn.cli import main


def test_small_study_writes_per_condition_metrics_and_the_report(tmp_path: Path) -> None:
    rc = main(["study", "--output", str(tmp_path), "--days", "2", "--trials-per-day", "1",
               "--conditions", "sitting_BMAT", "standing_BMAC", "--time-limit-s", "0.5",
               "--workers", "2", "--seed", "1"])
    assert rc == 0
    for name, mode, posture in (("sitting_BMAT", "BMAT", "sitting"),
                                ("standing_BMAC", "BMAC", "standing")):
        doc = json.loads((tmp_path / name / "metrics.json").read_text())
        assert doc["condition"] == {"mode": mode, "posture": posture}
        assert doc["episodes"] == 2 and doc["safety"] == "paper"
        assert [e["condition"]["day"] for e in doc["per_episode"]] == [1, 2]
    data = json.loads((tmp_path / "report" / "report.json").read_text())
    assert set(data["conditions"]) == {"sitting BMAT", "standing BMAC"}
    md = (tmp_path / "report" / "report.md").read_text()
    assert "sitting BMAT" in md and "Beside the paper" in md
    assert (tmp_path / "report" / "report.html").is_file()
    # regroup by day, a key the default grouping ignores
    rc = main(["report", str(tmp_path / "sitting_BMAT"), str(tmp_path / "standing_BMAC"),
               "--output", str(tmp_path / "by_day"), "--group-by", "day"])
    assert rc == 0
    data = json.loads((tmp_path / "by_day" / "report.json").read_text())
    assert {k: v["n"] for k, v in data["conditions"].items()} == {"day=1": 2, "day=2": 2}


def test_operator_lookup_is_pluggable_and_falls_back(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    made = []

    def lookup(mode: str, posture: str, seed: int) -> object:
        from sherlearn.teleop.scripted import ScriptedSurgeon

        made.append((mode, posture, seed))
        op = ScriptedSurgeon()
        op.reset = lambda seed=None: None  # type: ignore[method-assign]
        return op

    monkeypatch.setattr(evaluate, "OPERATOR_LOOKUPS", [lookup])
    rc = main(["study", "--output", str(tmp_path / "a"), "--days", "1", "--trials-per-day", "1",
               "--conditions", "sitting_BMAC", "--time-limit-s", "0.2", "--workers", "1"])
    assert rc == 0 and made == [("bmac", "sitting", 0)]

    monkeypatch.setattr(evaluate, "OPERATOR_LOOKUPS", [])
    monkeypatch.setattr(evaluate, "operator_lookup", lambda: None)
    capsys.readouterr()
    rc = main(["study", "--output", str(tmp_path / "b"), "--days", "1", "--trials-per-day", "1",
               "--conditions", "sitting_BMAC", "--time-limit-s", "0.2", "--workers", "1"])
    assert rc == 0
    assert "no operator models in this build" in capsys.readouterr().err
    doc = json.loads((tmp_path / "b" / "sitting_BMAC" / "metrics.json").read_text())
    assert doc["operator"] == "scripted"
