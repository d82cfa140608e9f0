"""`sherlearn record --video` on v1: ``observation.images.microscope`` is a lerobot video feature
(25 fps and the vision step's 128x128 frames by default) that lerobot itself decodes, and each
decoded frame is the microscope's view of that frame's observation: compared with MuJoCo's own
renderer on a replay of the same seeded episode (through AV1, so within a stated error), at the
default size (the vision step's frames, reused) and at another (the recorder's own renderer).
The images handed to the dataset writer, before the encoding, are MuJoCo's exactly."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

from sherlearn import cli  # noqa: E402
from sherlearn.agents import make_agent, parse_agent  # noqa: E402
from sherlearn.env.factory import make_env  # noqa: E402
from sherlearn.record import read_conditions  # noqa: E402

KEY = "observation.images.microscope"
SECONDS = 1.0
MAX_MEAN_ERR = 0.03
"""Mean |decoded - rendered| per pixel and channel (0..1) allowed through the AV1 encoding
(lerobot's default codec, crf 30); measured 0.013 at 128x128 and 0.018 at 64x64 (the frames of
this 1 s differ from each other by ~0.02: the exact check is on the images before encoding)."""


def rendered(size: tuple[int, int], stride: int, seed: int = 0) -> np.ndarray:
    """The expert's seeded v1 episode replayed here: MuJoCo's render of every ``stride``-th
    tick's observation, before the action chosen from it."""
    import mujoco

    env = make_env(version="v1", time_limit_s=SECONDS)
    agent = make_agent(parse_agent("expert"), seed=seed)
    renderer = mujoco.Renderer(env.sim.model, *size)
    images = []
    try:
        obs, _ = env.reset(seed=seed)
        agent.reset()
        for t in range(env.max_steps):
            if t % stride == 0:
                renderer.update_scene(env.sim.data, camera="microscope")
                images.append(renderer.render().copy())
            obs, _, term, trunc, _ = env.step(agent(obs))
            if term or trunc:
                break
    finally:
        renderer.close()
        env.close()
    return np.stack(images)


def decoded(root: Path) -> tuple[int, np.ndarray]:
    """lerobot's own load: the dataset's fps and every frame's image, HWC in 0..1."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("sherlearn/demos", root=root)
    return ds.fps, np.stack([ds[i][KEY].permute(1, 2, 0).numpy() for i in range(len(ds))])


def _record(root: Path, monkeypatch: pytest.MonkeyPatch, *flags: str) -> np.ndarray:
    """Record with the CLI; the images it handed to the dataset writer."""
    from sherlearn.record.writer import EpisodeWriter

    handed: list[np.ndarray] = []
    add = EpisodeWriter.add_frame

    def keep(self: EpisodeWriter, frame: dict[str, np.ndarray], task: str) -> None:
        handed.append(np.array(frame[KEY]))
        add(self, frame, task)

    monkeypatch.setattr(EpisodeWriter, "add_frame", keep)
    rc = cli.main(["record", "--root", str(root), "--video", "--episode-time-s", str(SECONDS),
                   "--no-log", "--no-keyboard", "--no-progress", *flags])
    if rc == 2:
        pytest.skip("no EGL offscreen rendering on this machine")
    assert rc == 0
    return np.stack(handed)


def _check_frames(handed: np.ndarray, got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_array_equal(handed, want)  # each frame its own tick's view, exactly
    assert got.shape == want.shape
    err = np.abs(got - want / 255.0).mean(axis=(1, 2, 3))
    assert err.max() < MAX_MEAN_ERR, err


def test_default_video_is_the_vision_step_s_frames_at_25_fps(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "d"
    handed = _record(root, monkeypatch)
    fps, got = decoded(root)
    assert fps == 25 and read_conditions(root)[0]["fps"] == 25
    _check_frames(handed, got, rendered((128, 128), stride=4))


def test_another_size_is_rendered_by_the_recorder(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    root = tmp_path / "d"
    handed = _record(root, monkeypatch, "--video-size", "64", "64", "--fps", "50")
    fps, got = decoded(root)
    assert fps == 50
    _check_frames(handed, got, rendered((64, 64), stride=2))


def test_the_sources_of_the_images() -> None:
    from sherlearn.record.microscope import Microscope, default_size

    env = make_env(version="v1", render_mode="rgb_array", height=96, width=96)
    v0 = make_env(render_mode="rgb_array", height=96, width=96)
    try:
        assert default_size(env) == (128, 128) and default_size(v0) == (96, 96)
        assert Microscope(env, (128, 128)).source == "vision step"
        assert Microscope(env, (64, 64)).source == "own renderer"
        assert Microscope(v0, (96, 96)).source == "env.render"
    finally:
        env.close()
        v0.close()
