"""End-to-end image policies: a v1 ``record --video`` dataset, ACT trained on its microscope
frames (``train --images``), evaluated in the loop with the camera rendered for it.

Independent sources: lerobot's own ``LeRobotDataset.__getitem__`` for the decoded frames,
lerobot's ``ACTPolicy.from_pretrained`` and processors for the checkpoint, and the simulator's
own render for the eval-time frame (against the recorded video)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sherlearn.cli import main

KEY = "observation.images.microscope"
SIZE = 128  # record's default on v1: the vision step's frames, stored as they are


@pytest.fixture(scope="module")
def video_demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("img") / "demos"
    rc = main(["record", "--root", str(root), "--version", "v1", "--agent", "expert",
               "--video", "--fps", "25",
               "--episodes", "2", "--episode-time-s", "1.2", "--no-log", "--no-progress",
               "--no-keyboard"])
    if rc == 2:
        pytest.skip("no offscreen rendering here: no video to train on")
    assert rc == 0
    return root


@pytest.fixture(scope="module")
def act_images(video_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("img") / "act"
    assert main(["train", "--dataset", str(video_demos), "--policy", "act", "--images",
                 "--output", str(out), "--steps", "3", "--batch-size", "4", "--chunk", "4",
                 "--n-action-steps", "2", "--no-progress"]) == 0
    return out


def test_frames_are_lerobots_own_decoding_row_by_row(video_demos: Path) -> None:
    from sherlearn.train.data import load_columns, open_dataset
    from sherlearn.train.frames import load_frames

    cols = load_columns(video_demos)
    frames = load_frames(cols)
    arr = frames.arrays[KEY]
    assert arr.dtype == np.uint8 and arr.shape == (cols.num_frames, 3, SIZE, SIZE)
    assert frames.nbytes == cols.num_frames * 3 * SIZE * SIZE
    ds = open_dataset(video_demos)
    for row in (0, 7, cols.num_frames - 1):
        item = ds[row]
        assert int(item["episode_index"]) == int(cols.episode_index[row])
        ref = np.round(item[KEY].numpy() * 255).astype(np.uint8)
        np.testing.assert_array_equal(arr[row], ref)
    sub = cols.subsample(5)  # --fps 5: every 5th frame of each episode
    sub_frames = load_frames(sub).arrays[KEY]
    keep = np.flatnonzero((np.arange(cols.num_frames) - cols.ep_start) % 5 == 0)
    np.testing.assert_array_equal(sub_frames, arr[keep])


def test_act_reads_the_image_and_lerobot_loads_it(act_images: Path) -> None:
    import torch
    from lerobot.configs.types import FeatureType
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    from sherlearn.policies.loader import load_policy

    policy = load_policy(act_images)
    assert policy.inputs[KEY].shape == (SIZE, SIZE, 3)
    obs = _observation(policy, seed=1)
    rng = np.random.default_rng(0)
    other = dict(obs, **{KEY: rng.integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)})
    policy.reset()
    a = policy(obs)
    policy.reset()
    assert np.array_equal(policy(obs), a)  # deterministic at eval
    policy.reset()
    assert not np.allclose(policy(other), a, atol=1e-6)  # the image reaches the model

    lr = ACTPolicy.from_pretrained(act_images)
    assert lr.config.input_features[KEY].type is FeatureType.VISUAL
    assert tuple(lr.config.input_features[KEY].shape) == (3, SIZE, SIZE)
    pre, post = make_pre_post_processors(lr.config, pretrained_path=str(act_images))
    composed = policy.compose(dict(obs)) if policy.compose is not None else obs
    batch = {"observation.state": torch.as_tensor(composed["observation.state"])[None],
             "observation.environment_state": torch.as_tensor(obs["observation.sclera_force"])[None],
             KEY: torch.as_tensor(obs[KEY]).permute(2, 0, 1)[None].float() / 255}
    lr.eval()
    lr.reset()
    with torch.no_grad():
        b = post(lr.select_action(pre(batch)))[0].numpy()
    np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6)


def _observation(policy: Any, seed: int) -> dict[str, Any]:
    """A v1 observation plus a rendered microscope frame at the policy's size."""
    from sherlearn.env.factory import EnvConfig, make_env

    env = make_env(EnvConfig(version="v1", time_limit_s=1.0))
    try:
        obs, _ = env.reset(seed=seed)
        obs = dict(obs)
        obs[KEY] = env.unwrapped.backend.render("microscope", SIZE, SIZE)
    finally:
        env.close()
    return obs


def test_eval_renders_the_frame_at_the_policys_rate(act_images: Path) -> None:
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.evaluate.jobs import EpisodeJob, run_job
    from sherlearn.policies.camera import CameraInput

    config = parse_agent(f"checkpoint:{act_images}", what="policy")
    agent = make_agent(config, seed=0, control_dt_s=0.01)
    assert agent.every == 4 and isinstance(agent.policy, CameraInput)  # 25 fps on 100 Hz
    renders: list[tuple[str, int, int]] = []
    real = CameraInput.frame

    def counting(self: CameraInput, key: str) -> Any:
        img = real(self, key)
        renders.append((key, *img.shape[:2]))
        return img

    CameraInput.frame = counting  # type: ignore[method-assign]
    try:
        result = run_job(EpisodeJob(0, 3, config, time_limit_s=0.4, version="v1"))
    finally:
        CameraInput.frame = real  # type: ignore[method-assign]
    assert len(result.trace["time_s"]) == 40
    assert renders == [(KEY, SIZE, SIZE)] * 10  # asked every 4th tick, at the trained size


def test_the_eval_frame_is_the_recorded_frame(video_demos: Path) -> None:
    """The expert replayed on episode 0's seed, its frames rendered by CameraInput at the
    dataset's rows, equals the recorded video up to the codec."""
    from sherlearn.agents import make_agent, parse_agent
    from sherlearn.env.factory import EnvConfig, make_env
    from sherlearn.policies.camera import CameraInput
    from sherlearn.robot.runner import EpisodeHooks, run_episode
    from sherlearn.train.data import load_columns
    from sherlearn.train.frames import load_frames

    cols = load_columns(video_demos)
    decoded = load_frames(cols).arrays[KEY]
    recorded, elsewhere = decoded[cols.episode_index == 0], decoded[cols.episode_index == 1]
    seed = 0  # record's --seed default: episode i has seed i
    expert = make_agent(parse_agent("expert"), seed=seed, control_dt_s=0.01)
    seen: list[np.ndarray] = []

    class Grab:
        def __init__(self) -> None:
            self.tick = 0

        def reset(self) -> None:
            getattr(expert, "reset", lambda: None)()

        def before_step(self, env: Any) -> None:
            getattr(expert, "before_step", lambda e: None)(env)

        def __call__(self, obs: dict[str, Any]) -> Any:
            if self.tick % 4 == 0:
                seen.append(obs[KEY].transpose(2, 0, 1))
            self.tick += 1
            return expert({k: v for k, v in obs.items() if k != KEY})

    cam = CameraInput(Grab(), {KEY: (SIZE, SIZE)})
    env = make_env(EnvConfig(version="v1", time_limit_s=1.2))
    try:
        run_episode(env, cam, seed=seed, hooks=EpisodeHooks(before_step=cam.before_step,
                                                            trace=False))
        vision = env.unwrapped.vision  # v1's vision step: its frame is the one reused
        assert vision is not None and cam.frame(KEY) is not None
        np.testing.assert_array_equal(cam.frame(KEY), vision.frame)
    finally:
        env.close()
    n = min(len(seen), len(recorded), len(elsewhere))
    assert n >= 25
    got = np.stack(seen[:n]).astype(float)
    err = np.abs(got - recorded[:n]).mean()
    other = np.abs(got - elsewhere[:n]).mean()  # episode 1: another seed, another layout
    # the codec (AV1, yuv420p, lerobot's crf 30) blurs the thin coloured vessels (~4.6 of 255
    # on average at 48x48); a frame of another layout is several times further away
    assert err < 8.0 and err < 0.5 * other, (err, other)


def test_diffusion_trains_on_the_image_with_its_crop(video_demos: Path, tmp_path: Path) -> None:
    import torch

    from sherlearn.policies.loader import load_policy

    out = tmp_path / "diffusion"
    assert main(["train", "--dataset", str(video_demos), "--policy", "diffusion", "--images",
                 "--output", str(out), "--steps", "2", "--batch-size", "4", "--chunk", "8",
                 "--n-action-steps", "4", "--no-progress"]) == 0
    policy = load_policy(out)
    cfg = policy.config["model"]["lerobot_overrides"]
    assert cfg["crop_shape"] == [112, 112]  # 7/8 of 128
    obs = _observation(policy, seed=2)
    other = dict(obs, **{KEY: np.zeros((SIZE, SIZE, 3), dtype=np.uint8)})
    acts = []
    for o in (obs, obs, other):
        policy.reset()
        torch.manual_seed(0)  # the same denoising noise
        acts.append(policy(o))
    np.testing.assert_array_equal(acts[0], acts[1])
    assert not np.allclose(acts[0], acts[2], atol=1e-6)
