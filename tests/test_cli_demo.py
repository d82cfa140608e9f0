"""The CLI's front door: help that teaches, the default demo, one-line errors."""

import json

from sherlearn.cli import main


def test_help_lists_the_workflow(capsys) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("record", "train", "eval", "demo"):
        assert word in out


def test_demo_runs_the_scripted_surgeon(tmp_path, capsys) -> None:
    assert main(["demo", "--episodes", "1", "--output", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert rows[0]["success"] is True and rows[0]["right_max_mN"] < 120.0
    assert (tmp_path / "forces.png").stat().st_size > 1000
    assert "1/1 trials completed" in capsys.readouterr().out


def test_bad_input_is_a_one_line_error(capsys) -> None:
    assert main(["demo", "--episodes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--episodes" in err[0]


def test_a_named_output_is_not_overwritten(tmp_path, capsys) -> None:
    (tmp_path / "summary.json").write_text("[]")
    assert main(["demo", "--episodes", "1", "--output", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--force" in err[0]
    assert (tmp_path / "summary.json").read_text() == "[]"


def test_no_subcommand_means_demo_with_its_flags(tmp_path) -> None:
    assert main(["--episodes", "1", "--output", str(tmp_path)]) == 0
    assert (tmp_path / "summary.json").exists()
