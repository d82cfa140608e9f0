"""``sherlearn record``'s progress bar: which episode of how many, the simulated time against the
episode's length, and 100 % when an episode ends before its time limit (the scripted surgeon's
do, at ~22 s of the 60 s limit: the bar used to stop near 36 %)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sherlearn.record.session import Controls, RecordConfig, record_session
from sherlearn.teleop.scripted import ScriptedSurgeon


class EndAt(Controls):
    """Ends every episode early (as the right-arrow key does) after ``ticks`` control ticks."""

    def __init__(self, ticks: int) -> None:
        super().__init__(keyboard=False)
        self.ticks = ticks

    def poll(self, attempt: int, tick: int) -> None:
        if tick + 1 >= self.ticks:
            self.events["exit_early"] = True


def _bars(err: str, episode: int, of: int) -> list[str]:
    """Every drawing of one episode's bar (tqdm redraws a line after a carriage return)."""
    return [s for s in re.split(r"[\r\n]", err) if f"episode {episode}/{of} " in s and "%" in s]


def test_the_bar_counts_episodes_and_closes_at_100_percent_when_one_ends_early(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record_session(RecordConfig(root=tmp_path / "d", episodes=2, episode_time_s=60.0,
                                progress=True, log=False, keyboard=False), ScriptedSurgeon(),
                   controls=EndAt(80))
    err = capsys.readouterr().err
    for k in (1, 2):
        bars = _bars(err, k, 2)
        assert bars, f"no bar for episode {k}/2 in:\n{err[-1500:]}"
        assert re.search(r"100%\|.*\| 0\.8/0\.8 s", bars[-1]), bars[-1]
        assert all("/60.0 s" in b or "/0.8 s" in b for b in bars), bars


def test_an_episode_at_its_time_limit_reads_its_length(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record_session(RecordConfig(root=tmp_path / "d", episodes=1, episode_time_s=0.5,
                                progress=True, log=False, keyboard=False), ScriptedSurgeon())
    bars = _bars(capsys.readouterr().err, 1, 1)
    assert bars and re.search(r"100%\|.*\| 0\.5/0\.5 s", bars[-1]), bars[-3:]
