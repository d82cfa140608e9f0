"""Atomic saves and `sherlearn repair`: a save interrupted at any of its steps leaves a dataset
that plain lerobot loads; `--resume` on a damaged dataset refuses in one line and writes
nothing; `sherlearn repair` restores the last good state (a backup of the rest), then
`--resume` works. Synthetic frames (tests/test_record_dataset.py) except for the CLI runs."""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from test_record_dataset import frames, write  # noqa: E402

from sherlearn import cli  # noqa: E402
from sherlearn.errors import DatasetError  # noqa: E402
from sherlearn.record import (  # noqa: E402
    EpisodeWriter,
    files,
    load_dataset,
    read_conditions,
)

REPO = "sherlearn/test"
RECORD = ["record", "--resume", "--episodes", "1", "--episode-time-s", "0.1", "--no-log",
          "--no-progress", "--no-keyboard", "--repo-id", REPO]


def tree(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def plain(root: Path) -> object:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(REPO, root=root)


def contiguous(root: Path, n: int) -> None:
    ds = plain(root)
    assert ds.num_episodes == n  # type: ignore[attr-defined]
    hf = ds.hf_dataset.with_format("numpy")  # type: ignore[attr-defined]
    assert sorted(set(np.asarray(hf["episode_index"]).tolist())) == list(range(n))
    assert list(np.asarray(hf["index"])) == list(range(len(ds)))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def four(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("atomic") / "four"
    write(root, [12, 9, 11, 10])
    return root


def _truncate(root: Path, rel: str) -> None:
    p = root / rel
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _edit_info(root: Path) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    info["total_frames"] += 5
    (root / "meta/info.json").write_text(json.dumps(info, indent=4))


DAMAGE = {  # what is done -> (episodes kept by repair, text in the refusal)
    "truncated data, episode 1": (lambda r: _truncate(r, "data/chunk-000/file-001.parquet"),
                                  1, "file-001.parquet is"),
    "truncated data, last episode": (lambda r: _truncate(r, "data/chunk-000/file-003.parquet"),
                                     3, "truncated"),
    "missing episode metadata": (
        lambda r: (r / "meta/episodes/chunk-000/file-002.parquet").unlink(), 2, "is missing"),
    "info.json edited": (_edit_info, 4, "meta/info.json is not the one last saved"),
    "truncated info.json": (lambda r: _truncate(r, "meta/info.json"), 4, "info.json is"),
    "plain dataset, truncated data": (
        lambda r: (_truncate(r, "data/chunk-000/file-002.parquet"),
                   (r / "meta/sherlearn.json").unlink()), 2, "no parquet footer"),
}


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_resume_refuses_damage_writes_nothing_then_repair(
        kind: str, four: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    damage, kept, needle = DAMAGE[kind]
    root = tmp_path / "ds"
    shutil.copytree(four, root)
    conds = read_conditions(four)
    damage(root)
    before = tree(root)
    capsys.readouterr()
    assert cli.main([*RECORD, "--root", str(root)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert f"sherlearn repair --root {root}" in err
    assert tree(root) == before  # the refusal wrote nothing
    with pytest.raises(DatasetError, match="sherlearn repair"):
        load_dataset(root)

    assert cli.main(["repair", "--root", str(root), "--dry-run"]) == 0
    assert tree(root) == before
    assert cli.main(["repair", "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert f"holds {kept} episode(s)" in out
    (backup,) = tmp_path.glob("ds.repair-*")
    moved = set(tree(backup))
    assert (set(before) - set(tree(root))) <= moved  # every file taken away is in the backup
    contiguous(root, kept)
    if kept == 4:  # the last commit restored byte for byte (the sidecar is recommitted)
        side = "meta/sherlearn.json"
        assert {k: v for k, v in tree(root).items() if k != side} == \
            {k: v for k, v in tree(four).items() if k != side}
    if "plain" not in kind:
        assert read_conditions(root) == {k: v for k, v in conds.items() if k < kept}
    assert cli.main(["repair", "--root", str(root)]) == 0  # now: nothing to repair
    assert "nothing is damaged" in capsys.readouterr().out

    assert cli.main([*RECORD, "--root", str(root)]) == 0
    contiguous(root, kept + 1)


def test_repair_rebuilds_info_and_stats_as_lerobot_writes_them(four: Path,
                                                                 tmp_path: Path) -> None:
    """Dropping back to 2 episodes gives the info.json and (to round-off) the stats.json of a
    dataset written with those 2 episodes only."""
    from sherlearn.record.repair import repair

    root = tmp_path / "ds"
    shutil.copytree(four, root)
    _truncate(root, "data/chunk-000/file-002.parquet")
    res = repair(root)
    assert (res.episodes, res.frames, res.dropped) == (2, 21, (2, 3))
    ref = tmp_path / "ref"
    write(ref, [12, 9])
    info, want = (json.loads((r / "meta/info.json").read_text()) for r in (root, ref))
    assert info == want
    got, want = (json.loads((r / "meta/stats.json").read_text()) for r in (root, ref))
    assert got.keys() == want.keys()
    for key in want:
        for stat in want[key]:
            np.testing.assert_allclose(got[key][stat], want[key][stat], rtol=1e-6, atol=1e-6,
                                       err_msg=f"{key}/{stat}")


class _Killed(BaseException):
    """Stands for SIGKILL at one step of a save (raised by the test hook)."""


def _steps_of_one_save(tmp_path: Path) -> list[str]:
    root, trace = tmp_path / "steps", tmp_path / "trace.txt"
    write(root, [6])
    w = EpisodeWriter.resume(root, REPO)
    for fr in frames(7, seed=3):
        w.add_frame(fr, "a new task")
    os.environ["SHERLEARN_TEST_SAVE_TRACE"] = str(trace)
    try:
        w.save_episode({"seed": 1})
    finally:
        del os.environ["SHERLEARN_TEST_SAVE_TRACE"]
    w.finalize()
    return trace.read_text().splitlines()


def test_a_save_stopped_at_any_step_loads_and_resumes(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Each step of a save that adds a task: stopped there, plain lerobot loads the committed
    episodes (2, or 3 once info.json is renamed in); resume completes a save whose publish had
    begun and goes on with contiguous indices."""
    steps = _steps_of_one_save(tmp_path)
    assert steps[0] == "save episode 1" and steps[-1] == "published"
    assert steps.index("replace meta/info.json") == len(steps) - 2  # info.json: last rename
    assert {"write meta/tasks.parquet", "write data/chunk-000/file-001.parquet",
            "write meta/episodes/chunk-000/file-001.parquet", "sidecar written"} <= set(steps)
    base = tmp_path / "base"
    write(base, [6, 8])
    for k, step in enumerate(steps):
        root = tmp_path / f"stop{k}"
        shutil.copytree(base, root)
        w = EpisodeWriter.resume(root, REPO)
        for fr in frames(7, seed=3):
            w.add_frame(fr, "a new task")
        calls = iter(range(len(steps)))

        def hook(name: str, stop: int = k, calls: Iterator[int] = calls) -> None:
            if next(calls) == stop:
                raise _Killed(name)

        monkeypatch.setattr(files, "test_hook", hook)  # every save step calls files.test_hook
        with pytest.raises(_Killed):
            w.save_episode({"seed": 2})
        monkeypatch.undo()
        committed = 3 if k > steps.index("replace meta/info.json") else 2
        ds = plain(root)
        assert ds.num_episodes == committed, step  # type: ignore[attr-defined]
        assert len(ds) == 14 + 7 * (committed == 3)  # type: ignore[arg-type]
        ours = load_dataset(root)  # no damage; the uncommitted episode's rows left out
        assert ours.num_episodes == committed and len(ours.hf_dataset) == len(ds), step
        assert sorted(read_conditions(root)) == list(range(committed)), step
        published = k > steps.index("publish")  # the sidecar names the new state
        w2 = EpisodeWriter.resume(root, REPO)
        assert w2.num_episodes == (3 if published else 2), step
        assert not (root / files.STAGE).exists()
        for fr in frames(5, seed=4):
            w2.add_frame(fr, "t")
        w2.save_episode({"seed": 9})
        w2.finalize()
        contiguous(root, w2.num_episodes)
        assert sorted(read_conditions(root)) == list(range(w2.num_episodes))


def test_a_sidecar_from_before_atomic_saves_resumes(four: Path, tmp_path: Path) -> None:
    """A commit written before sizes and ``previous`` were recorded (files as a list) still
    checks, resumes, and is then written in the new form."""
    root = tmp_path / "ds"
    shutil.copytree(four, root)
    side_path = root / "meta/sherlearn.json"
    side = json.loads(side_path.read_text())
    side["commit"]["files"] = sorted(side["commit"]["files"])
    side.pop("previous", None)
    side_path.write_text(json.dumps(side))
    assert load_dataset(root).num_episodes == 4
    write(root, [5], resume=True)
    contiguous(root, 5)
    side = json.loads(side_path.read_text())
    assert isinstance(side["commit"]["files"], dict) and side["previous"]["total_episodes"] == 4


def test_repair_with_no_intact_episode_leaves_an_empty_dataset_to_resume(
        four: Path, tmp_path: Path) -> None:
    from sherlearn.record.repair import repair

    root = tmp_path / "ds"
    shutil.copytree(four, root)
    _truncate(root, "data/chunk-000/file-000.parquet")
    res = repair(root)
    assert (res.episodes, res.dropped) == (0, (0, 1, 2, 3))
    assert not (root / "meta/stats.json").exists() and (res.backup / "meta/stats.json").exists()
    assert repair(root).lines[0] == "nothing is damaged"
    write(root, [7], resume=True)
    contiguous(root, 1)
    assert read_conditions(root)[0] == {"seed": 0, "mode": "bmat"}


def test_resume_removes_lerobots_temporary_folders(four: Path, tmp_path: Path) -> None:
    """Staged camera frames and video folders of an episode a kill cut off: removed on resume
    (lerobot would encode leftover frames into the next episode's video)."""
    root = tmp_path / "ds"
    shutil.copytree(four, root)
    frame = root / "images/observation.images.microscope/episode-000004/frame-000000.png"
    frame.parent.mkdir(parents=True)
    frame.write_bytes(b"png")
    (root / "tmpk1ll3d").mkdir()
    assert load_dataset(root).num_episodes == 4  # no damage: nothing a load reads
    w = EpisodeWriter.resume(root, REPO)
    assert not (root / "images").exists() and not (root / "tmpk1ll3d").exists()
    assert [line.split()[1] for line in w.recovered] == ["images/", "tmpk1ll3d/"]
    w.finalize()
