"""The sclera force inside observation.state (features.STATE_FORCE_NAMES): the same numbers as
observation.sclera_force wherever a frame is made (the environment, the importers, a session
log read back), and what was recorded before it (a 29-element state) still reads."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import sherlearn  # noqa: E402,F401  (registers the ids)
from sherlearn.features import (  # noqa: E402
    FEATURES,
    LEGACY_STATE_DIM,
    STATE_FORCE_NAMES,
    STATE_FORCE_SLICE,
    STATE_NAMES,
    fill_copies,
)
from sherlearn.policies.specs import FeatureSpec  # noqa: E402


def test_layout_appends_the_force_and_keeps_every_older_index() -> None:
    assert STATE_NAMES[STATE_FORCE_SLICE] == STATE_FORCE_NAMES
    assert STATE_FORCE_NAMES == ("right_Fx", "right_Fy", "left_Fx", "left_Fy")
    assert LEGACY_STATE_DIM == 29 and STATE_NAMES[LEGACY_STATE_DIM - 1] == "trial_progress"
    assert len(set(STATE_NAMES)) == len(STATE_NAMES)


@pytest.mark.parametrize("env_id", ["sherlearn/VesselFollowing-v0",
                                    "sherlearn/VesselFollowing-v1"])
def test_environment_state_carries_the_sclera_force(env_id: str) -> None:
    env = gym.make(env_id, time_limit_s=1.0, vision=False) if env_id.endswith("v1") \
        else gym.make(env_id, time_limit_s=1.0)
    obs, _ = env.reset(seed=0)
    loaded = 0.0
    for _ in range(40):  # push the right tool sideways: a real lateral load
        obs, *_ = env.step(np.r_[0.0, 2e-3, 0.0, 0, 0, 0, np.zeros(6)].astype(np.float32))
        np.testing.assert_array_equal(obs["observation.state"][STATE_FORCE_SLICE],
                                      obs["observation.sclera_force"])
        loaded = max(loaded, float(np.abs(obs["observation.sclera_force"]).max()))
    assert loaded > 5e-3  # mN-scale, not zeros
    assert env.observation_space["observation.state"].shape == (len(STATE_NAMES),)
    env.close()


def test_importer_frames_get_the_state_force_from_the_sclera_force() -> None:
    frame = {f.key: np.full(f.dim, np.nan, dtype=np.float32) for f in FEATURES}
    frame["observation.sclera_force"] = np.array([0.01, -0.02, 0.03, -0.04], np.float32)
    src_state = frame["observation.state"]
    out = fill_copies(frame)
    np.testing.assert_array_equal(out["observation.state"][STATE_FORCE_SLICE],
                                  frame["observation.sclera_force"])
    assert np.isnan(src_state).all()  # a copy, the source rows untouched
    np.testing.assert_array_equal(out["observation.environment_state"],
                                  out["observation.sclera_force"])


def test_session_log_from_before_reads_with_the_force_filled_in() -> None:
    from sherlearn.record.mcap_read import _frame, feature_names_match

    names = dict(zip(STATE_NAMES[:LEGACY_STATE_DIM], np.arange(LEGACY_STATE_DIM) * 1.0,
                     strict=True))
    obs = {f.key.removeprefix("observation."): {n: 0.5 for n in f.names}
           for f in FEATURES if f.key.startswith("observation.")}
    obs["state"] = names  # an older log: no force names in its state
    obs["sclera_force"] = dict(zip(STATE_FORCE_NAMES, (0.1, 0.2, 0.3, 0.4), strict=True))
    act = {n: 0.0 for f in FEATURES if f.key == "action" for n in f.names}
    saf = {f.key.removeprefix("safety."): {n: 0.0 for n in f.names}
           for f in FEATURES if f.key.startswith("safety.")}
    frame = _frame(obs, act, saf)
    np.testing.assert_array_equal(frame["observation.state"][:LEGACY_STATE_DIM],
                                  np.arange(LEGACY_STATE_DIM))
    np.testing.assert_allclose(frame["observation.state"][STATE_FORCE_SLICE],
                               [0.1, 0.2, 0.3, 0.4], rtol=1e-7)
    meta = {"features": {f.key: f.lerobot() for f in FEATURES}}
    assert feature_names_match(meta) == []
    meta["features"]["observation.state"] = {
        "dtype": "float32", "shape": [LEGACY_STATE_DIM],
        "names": list(STATE_NAMES[:LEGACY_STATE_DIM])}
    assert feature_names_match(meta) == []
    meta["features"]["observation.state"]["names"] = list(STATE_NAMES[1:LEGACY_STATE_DIM + 1])
    assert feature_names_match(meta) != []


def test_checkpoint_on_the_older_state_reads_its_prefix() -> None:
    from sherlearn.policies.policy import Policy, check_features

    legacy = FeatureSpec("observation.state", (LEGACY_STATE_DIM,),
                         STATE_NAMES[:LEGACY_STATE_DIM])
    action = FeatureSpec("action", (12,))
    check_features("ckpt", {"observation.state": legacy}, action)  # accepted
    seen = []

    class Actor:
        def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
            seen.append(obs["observation.state"])
            return np.zeros(12, np.float32)

        def reset(self) -> None: ...

    pol = Policy("bc", Actor(), {"observation.state": legacy}, action, {},
                 "ckpt")  # type: ignore[arg-type]
    state = np.arange(len(STATE_NAMES), dtype=np.float32)
    pol({"observation.state": state})
    np.testing.assert_array_equal(seen[0], state[:LEGACY_STATE_DIM])
    shifted = FeatureSpec("observation.state", (LEGACY_STATE_DIM,),
                          STATE_NAMES[1:LEGACY_STATE_DIM + 1])
    from sherlearn.errors import CheckpointError

    with pytest.raises(CheckpointError, match=r"\(29,\).*\(33,\)"):
        check_features("ckpt", {"observation.state": shifted}, action)
