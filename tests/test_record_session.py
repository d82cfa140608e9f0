"""`sherlearn record` end to end on the simulated pair: the dataset loads with plain lerobot and
iterates with action chunks, nominal and applied commands differ where the safety layer acts,
lower fps subsamples, controls (re-record, stop, Ctrl-C), and bad input."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.agents import parse_agent, register_agent  # noqa: E402
from sherlearn.errors import ConfigError  # noqa: E402
from sherlearn.record import load_dataset, read_conditions  # noqa: E402
from sherlearn.record.session import Controls, RecordConfig, record_session  # noqa: E402
from sherlearn.teleop.scripted import ScriptedSurgeon  # noqa: E402

REPO = "sherlearn/demos"


class Pusher:
    """Pushes the right tool sideways (+x_B at 2 mm/s): the sclera force reaches the AFC
    threshold within ~0.8 s and the safety layer takes over that axis."""

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        a = np.zeros(12, np.float32)
        a[0] = 0.002
        return a


register_agent("test-pusher", lambda ctx: Pusher())


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("rec")
    root, log = base / "demos", base / "session.mcap"
    rc = cli.main(["record", "--episodes", "2", "--root", str(root), "--episode-time-s", "1.2",
                   "--operator", "test-pusher", "--safety", "paper", "--seed", "3",
                   "--log", str(log), "--no-keyboard", "--no-progress"])
    assert rc == 0
    return root, log


def test_record_loads_with_lerobot_and_iterates_action_chunks(recorded: tuple[Path, Path]
                                                             ) -> None:
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = recorded
    chunk = [i / 100 for i in range(10)]
    ds = LeRobotDataset(REPO, root=root, delta_timestamps={"action": chunk})
    assert ds.num_episodes == 2 and len(ds) == 240 and ds.fps == 100
    n = 0
    for batch in torch.utils.data.DataLoader(ds, batch_size=64, shuffle=True):
        assert batch["action"].shape[1:] == (10, 12)
        assert batch["observation.sclera_force"].shape[1:] == (4,)
        n += batch["action"].shape[0]
    assert n == 240
    assert "follow the vessels" in ds[0]["task"]


def test_nominal_and_applied_differ_where_the_safety_layer_acted(recorded: tuple[Path, Path]
                                                                ) -> None:
    hf = load_dataset(recorded[0]).hf_dataset.with_format("numpy")
    nominal = np.stack(hf["action"])[:, :6]
    applied = np.stack(hf["safety.applied_twist"])[:, :6]
    afc = np.stack(hf["safety.afc_active"])[:, :2].max(axis=1) > 0
    diff = np.abs(nominal - applied).max(axis=1)
    assert afc.sum() > 10, "the push should activate AFC"
    assert (diff[afc] > 1e-5).all()
    assert np.allclose(nominal[~afc], applied[~afc], atol=1e-6)
    force_mN = np.hypot(*np.stack(hf["observation.sclera_force"])[:, :2].T) * 1e3
    assert force_mN.max() > 90


def test_conditions_and_seeds(recorded: tuple[Path, Path]) -> None:
    conds = read_conditions(recorded[0])
    assert [conds[i]["seed"] for i in (0, 1)] == [3, 4]
    c = conds[0]
    assert (c["mode"], c["posture"], c["operator"], c["safety"]) == (
        "bmat", "sitting", "test-pusher", "paper")
    assert c["frames"] == 120 and c["log"]["attempt"] == 0
    assert c["task"].startswith("follow the vessels ")


def test_lower_fps_subsamples_every_nth_tick(tmp_path: Path) -> None:
    root = tmp_path / "d25"
    res = record_session(RecordConfig(root=root, fps=25, episode_time_s=0.5, progress=False,
                                      keyboard=False, log_path=tmp_path / "l.mcap"),
                         ScriptedSurgeon())
    assert res.saved == [0]
    ds = load_dataset(root)
    assert ds.fps == 25 and len(ds) == 13  # ticks 0, 4, ..., 48
    from sherlearn.record.mcap_log import read_session

    _, attempts = read_session(tmp_path / "l.mcap")
    (att,) = list(attempts)
    assert len(att.frames) == 50  # the log keeps every 100 Hz tick
    hf = ds.hf_dataset.with_format("numpy")
    np.testing.assert_array_equal(np.stack(hf["observation.state"]),
                                  np.stack([f["observation.state"] for f in att.frames[::4]]))


def test_bad_fps_lists_valid_ones() -> None:
    with pytest.raises(ConfigError, match="choose one of: 100, 50, 25, 20, 10, 5, 4, 2, 1"):
        RecordConfig(root=Path("x"), fps=30).stride(100.0)


def test_unknown_operator_lists_names() -> None:
    with pytest.raises(ConfigError, match="unknown agent 'nobody'; pass .*scripted"):
        parse_agent("nobody")


def test_cli_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    rc = cli.main(["record", "--root", str(tmp_path / "x"), "--fps", "30", "--no-log"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "--fps 30" in err
    rc = cli.main(["record", "--root", str(tmp_path / "x"), "--operator", "nobody", "--no-log"])
    assert rc == 2 and "unknown --operator 'nobody'" in capsys.readouterr().err


class Scripted(Controls):
    """Drives the controls from code: {(attempt, tick): event}."""

    def __init__(self, plan: dict[tuple[int, int], str]) -> None:
        super().__init__(keyboard=False)
        self.plan = plan

    def poll(self, attempt: int, tick: int) -> None:
        what = self.plan.get((attempt, tick))
        if what == "rerecord":
            self.events["rerecord_episode"] = self.events["exit_early"] = True
        elif what == "early":
            self.events["exit_early"] = True
        elif what == "stop":
            self.events["stop_recording"] = self.events["exit_early"] = True
        elif what == "ctrl-c":
            raise KeyboardInterrupt


def test_rerecord_end_early_and_stop(tmp_path: Path) -> None:
    root = tmp_path / "ctl"
    controls = Scripted({(0, 9): "rerecord", (1, 19): "early", (2, 29): "stop"})
    res = record_session(RecordConfig(root=root, episodes=5, episode_time_s=0.6,
                                      progress=False, log=False), ScriptedSurgeon(),
                         controls=controls)
    assert res.saved == [0, 1] and res.discarded == 1 and res.stopped
    conds = read_conditions(root)
    assert conds[0]["frames"] == 20 and conds[0]["ended_early"] and conds[0]["seed"] == 0
    assert conds[1]["frames"] == 30 and conds[1]["seed"] == 1
    assert load_dataset(root).num_episodes == 2


def test_ctrl_c_discards_only_the_current_episode(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "int"
    cfg = RecordConfig(root=root, episodes=3, episode_time_s=0.3, progress=False,
                       log_path=tmp_path / "int.mcap")
    with pytest.raises(KeyboardInterrupt):
        record_session(cfg, ScriptedSurgeon(), controls=Scripted({(1, 15): "ctrl-c"}))
    err = capsys.readouterr().err
    assert "interrupted during episode 1: it was discarded (16 frames)" in err
    assert load_dataset(root).num_episodes == 1
    from sherlearn.record.mcap_log import read_session

    _, attempts = read_session(tmp_path / "int.mcap")
    assert [(a.status, a.reason) for a in attempts] == [("saved", ""),
                                                        ("discarded", "interrupted")]
    # resume continues with contiguous indices and seeds
    res = record_session(RecordConfig(root=root, episodes=1, episode_time_s=0.3, resume=True,
                                      progress=False, log=False), ScriptedSurgeon())
    assert res.saved == [1]
    assert read_conditions(root)[1]["seed"] == 1


class Failing:
    """Raises on its 11th call of the second episode, as a broken device driver might."""

    def __init__(self) -> None:
        self.calls = 0

    episodes = -1

    def reset(self) -> None:
        self.episodes += 1
        self.calls = 0

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self.calls += 1
        if self.episodes == 1 and self.calls == 11:
            raise RuntimeError("device unplugged")
        return np.zeros(12, np.float32)


def test_an_exception_discards_only_the_current_episode(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    root = tmp_path / "exc"
    with pytest.raises(RuntimeError, match="device unplugged"):
        record_session(RecordConfig(root=root, episodes=3, episode_time_s=0.2,
                                    operator="test-failing", progress=False, log=False,
                                    keyboard=False), Failing())
    err = capsys.readouterr().err
    assert "stopped by an error during episode 1: it was discarded (10 frames)" in err
    assert load_dataset(root).num_episodes == 1


def test_video_in_a_fresh_process(tmp_path: Path) -> None:
    """--video renders the microscope offscreen (MUJOCO_GL=egl must precede mujoco's import,
    hence a fresh process) and stores it as lerobot video."""
    import subprocess
    import sys

    root = tmp_path / "video"
    proc = subprocess.run(
        [sys.executable, "-m", "sherlearn", "record", "--root", str(root), "--video",
         "--video-size", "32", "32", "--fps", "50", "--episode-time-s", "0.2", "--no-log",
         "--no-progress", "--no-keyboard"],
        env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"},
        capture_output=True, text=True, timeout=150)
    if proc.returncode == 2 and "offscreen rendering failed" in proc.stderr:
        pytest.skip("no EGL offscreen rendering on this machine")
    assert proc.returncode == 0, proc.stderr[-2000:]
    ds = load_dataset(root)
    img = ds[3]["observation.images.microscope"]
    assert tuple(img.shape) == (3, 32, 32) and float(img.max()) > 0
