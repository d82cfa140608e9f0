"""``sherlearn study``: the paper's conditions in silico (tiny), then the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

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


def test_study_builds_one_operator_agent_per_condition(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Each condition is the agent operator:MODE:POSTURE:SEED of sherlearn.agents (the surgeon
    from --seed; no fallback), and a condition may be given in that spelling."""
    import sherlearn.teleop.operators as operators

    made = []
    real = operators.make_operator

    def spy(mode: str, posture: str, seed: int, **kw: object) -> object:
        made.append((mode, posture, seed))
        return real(mode, posture, seed=seed, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(operators, "make_operator", spy)
    rc = main(["study", "--output", str(tmp_path / "a"), "--days", "1", "--trials-per-day", "1",
               "--conditions", "operator:bmac:sitting", "--time-limit-s", "0.2", "--workers",
               "1", "--seed", "4"])
    assert rc == 0 and made == [("bmac", "sitting", 4)]
    doc = json.loads((tmp_path / "a" / "sitting_BMAC" / "metrics.json").read_text())
    assert doc["operator"] == "sherlearn.teleop.operators"
    assert doc["condition"] == {"mode": "BMAC", "posture": "sitting"}
