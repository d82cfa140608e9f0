"""`sherlearn record` in the surgical world (issue 16): by default the human-like expert on v1;
v0 and the scripted surgeon on request; the operators' v1 brain on v1; ``observation.vision``
recorded when the environment's observation has it, and ``--resume`` on a dataset without it
goes on without it.

Each recording is checked against the same agent run by the episode runner on an environment
built here (``make_env``), not against the recorder's own bookkeeping."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.agents import make_agent, parse_agent  # noqa: E402
from sherlearn.env.factory import make_env  # noqa: E402
from sherlearn.errors import DatasetError  # noqa: E402
from sherlearn.features import VISION_FEATURE  # noqa: E402
from sherlearn.record import load_dataset, read_conditions  # noqa: E402
from sherlearn.record.session import Controls, RecordConfig, record_session  # noqa: E402
from sherlearn.robot.runner import EpisodeHooks, run_episode  # noqa: E402

VISION = VISION_FEATURE.key
FLAGS = ["--no-log", "--no-keyboard", "--no-progress"]


def columns(root: Path, *keys: str) -> dict[str, np.ndarray]:
    """The dataset's columns as lerobot stores them."""
    table = load_dataset(root).hf_dataset.with_format("numpy")
    return {k: np.stack(table[k]) for k in keys}


def reference(spec: str, version: str, seconds: float, seed: int = 0) -> dict[str, np.ndarray]:
    """``spec``'s actions and states, run by the episode runner on a fresh ``version`` env."""
    env = make_env(version=version, time_limit_s=seconds)
    agent = make_agent(parse_agent(spec), seed=seed)
    rows: dict[str, list[np.ndarray]] = {}

    def keep(frame: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        for k in ("action", "observation.state", VISION):
            if k in frame:
                rows.setdefault(k, []).append(frame[k])

    try:
        run_episode(env, agent, seed=seed, hooks=EpisodeHooks(
            on_frame=keep, before_step=getattr(agent, "before_step", None), trace=False))
    finally:
        env.close()
    return {k: np.stack(v) for k, v in rows.items()}


def test_the_default_is_the_expert_on_v1(tmp_path: Path) -> None:
    root = tmp_path / "d"
    assert cli.main(["record", "--root", str(root), "--episode-time-s", "0.3", *FLAGS]) == 0
    cond = read_conditions(root)[0]
    assert cond["operator"] == "expert" and cond["version"] == "v1"
    got = columns(root, "action", "observation.state", VISION)
    want = reference("expert", "v1", 0.3)
    assert got["action"].shape == (30, 12)
    for key in ("action", "observation.state", VISION):  # v1's vision step is on by default
        np.testing.assert_array_equal(got[key], want[key])
    v0 = reference("expert", "v0", 0.3)
    assert not np.allclose(got["observation.state"], v0["observation.state"])


def test_v0_and_the_scripted_surgeon_on_request(tmp_path: Path) -> None:
    root = tmp_path / "d"
    assert cli.main(["record", "--root", str(root), "--version", "v0", "--agent", "scripted",
                     "--episode-time-s", "0.3", *FLAGS]) == 0
    cond = read_conditions(root)[0]
    assert cond["operator"] == "scripted" and "version" not in cond  # v0's as it was
    got = columns(root, "action", "observation.state")
    want = reference("scripted", "v0", 0.3)
    np.testing.assert_array_equal(got["action"], want["action"])
    np.testing.assert_array_equal(got["observation.state"], want["observation.state"])


def test_episode_length_defaults_to_the_version_s() -> None:
    from sherlearn.record.session import _make_env

    for version, limit in (("v0", 60.0), ("v1", 120.0)):
        env = _make_env(RecordConfig(root=Path("unused"), version=version))
        try:
            assert env.max_steps * env.control_dt_s == pytest.approx(limit)
        finally:
            env.close()


def test_an_operator_records_with_its_v1_brain_on_v1(tmp_path: Path) -> None:
    root = tmp_path / "d"
    assert cli.main(["record", "--root", str(root), "--agent", "operator:bmac:standing",
                     "--episode-time-s", "0.3", "--seed", "4", *FLAGS]) == 0
    cond = read_conditions(root)[0]
    assert cond["version"] == "v1" and cond["mode"] == "bmac"
    got = columns(root, "action")["action"]
    np.testing.assert_array_equal(got, reference("operator:bmac:standing:0:v1", "v1", 0.3,
                                                 seed=4)["action"])
    assert not np.allclose(got, reference("operator:bmac:standing:0:v0", "v1", 0.3,
                                          seed=4)["action"])


# ------------------------------------------------------------------------ observation.vision
class WithVision(gym.Wrapper):  # type: ignore[type-arg]
    """The contract of the environment's vision step (features.VISION_FEATURE): the key in the
    observation and its space. Its numbers here are a known function of the state (twice the
    first ten elements), so the test can tell where they went."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({
            **env.observation_space.spaces,
            VISION: gym.spaces.Box(-np.inf, np.inf, (VISION_FEATURE.dim,), dtype=np.float32)})

    def __getattr__(self, name: str) -> Any:  # control_dt_s, max_steps, sim, handle_wrench
        return getattr(self.env, name)

    @staticmethod
    def _add(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {**obs, VISION: (2.0 * obs["observation.state"][:10]).astype(np.float32)}

    def reset(self, **kw: Any) -> Any:
        obs, info = self.env.reset(**kw)
        return self._add(obs), info

    def step(self, action: Any) -> Any:
        obs, *rest = self.env.step(action)
        return (self._add(obs), *rest)


def plain(seconds: float) -> Any:
    """A v1 environment without its vision step."""
    env = make_env(version="v1", time_limit_s=seconds, vision=False)
    assert VISION not in env.observation_space.spaces
    return env


def _record(root: Path, env: Any, resume: bool = False, log: Path | None = None) -> Any:
    cfg = RecordConfig(root=root, episodes=1, fps=50, resume=resume, progress=False,
                       log=log is not None, log_path=log, version="v1")
    try:
        return record_session(cfg, make_agent(parse_agent("expert")), env=env,
                              controls=Controls(keyboard=False))
    finally:
        env.close()


def test_vision_is_recorded_where_the_observation_has_it(tmp_path: Path) -> None:
    root = tmp_path / "d"
    _record(root, WithVision(plain(0.2)))
    got = columns(root, VISION, "observation.state")
    assert got[VISION].shape == (10, 10)  # 0.2 s at 50 fps
    np.testing.assert_array_equal(got[VISION], 2.0 * got["observation.state"][:, :10])
    ds = load_dataset(root)
    assert ds.meta.features[VISION]["names"] == list(VISION_FEATURE.names)
    assert tuple(ds[3][VISION].shape) == (10,)
    with pytest.raises(DatasetError, match="only in the dataset: observation.vision"):
        _record(root, plain(0.1), resume=True)


def test_the_log_holds_vision_and_converts_back(tmp_path: Path) -> None:
    from sherlearn.record.convert import convert_log

    root, log = tmp_path / "d", tmp_path / "s.mcap"
    _record(root, WithVision(plain(0.2)), log=log)
    convert_log(log, tmp_path / "back")
    got, back = columns(root, VISION), columns(tmp_path / "back", VISION)
    np.testing.assert_array_equal(back[VISION], got[VISION])


def test_resume_without_vision_goes_on_without_it(tmp_path: Path) -> None:
    root = tmp_path / "d"
    _record(root, plain(0.1))
    res = _record(root, WithVision(plain(0.1)), resume=True)
    assert res.total_episodes == 2
    ds = load_dataset(root)
    assert VISION not in ds.meta.features and ds.num_episodes == 2


def test_resume_takes_the_dataset_s_fps(tmp_path: Path) -> None:
    root = tmp_path / "d"
    assert cli.main(["record", "--root", str(root), "--fps", "20", "--episode-time-s", "0.2",
                     *FLAGS]) == 0
    assert cli.main(["record", "--root", str(root), "--resume", "--episode-time-s", "0.2",
                     *FLAGS]) == 0
    ds = load_dataset(root)
    assert ds.fps == 20 and ds.num_episodes == 2 and ds.num_frames == 8
