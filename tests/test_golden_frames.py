"""Behaviour is unchanged: three seeded episodes' first 200 frames match the frames recorded
before the layout refactor of issue 13.

``tests/data/golden_frames_200.npz`` holds frames 0, 10, ..., 190 and 199 of three episodes of
``benchmarks/golden_frames.py``'s run at 6557527 (scripted surgeon in barrier mode, seed 0; BMAT
operator standing, paper mode, seed 0; BMAC operator standing, barrier mode, seed 1): every
observation key, the reward, the true sclera force, the time and every ``safety.*`` feature.
``observation.state`` has since gained the sclera force as its last four elements
(``features.STATE_FORCE_NAMES``): its first 29 are compared, the rest must be the sclera force.

The frames are compared within a tolerance, not bit for bit: the same code differs by ~1e-15
(float64) when numpy's BLAS picks another CPU kernel (OPENBLAS_CORETYPE=Haswell on this AVX-512
machine gives 3.5e-15), and CI may run on another CPU. Any change of behaviour moves them by far
more. The bit-for-bit check of whole episodes is ``benchmarks/golden_frames.py --compare``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmarks.golden_frames import record
from sherlearn.features import LEGACY_STATE_DIM, STATE_FORCE_SLICE

GOLDEN = Path(__file__).resolve().parent / "data" / "golden_frames_200.npz"
FRAMES = 200
ROWS = np.r_[0:FRAMES:10, FRAMES - 1]
EPISODES = ["barrier-scripted-0", "paper-bmat-0", "barrier-bmac-1"]


@pytest.mark.parametrize("episode", EPISODES)
def test_first_frames_match_the_recording_before_the_refactor(episode: str) -> None:
    safety, name, seed = episode.split("-")
    golden = np.load(GOLDEN)
    want = {k.split("/", 1)[1]: golden[k] for k in golden.files if k.startswith(episode + "/")}
    got = record(safety, name, int(seed), max_frames=FRAMES)
    assert len(got["reward"]) == FRAMES, "the episode ended within the frames compared"
    assert sorted(want) == sorted(set(got) & set(want)), "keys of the recording went missing"
    for key, ref in want.items():
        new = got[key][ROWS]
        if key == "observation.state" and ref.shape[1] == LEGACY_STATE_DIM:
            # recorded before the sclera force was appended to the state: the older columns
            # must match; the appended ones are the sclera force, as recorded now
            np.testing.assert_array_equal(new[:, STATE_FORCE_SLICE],
                                          got["observation.sclera_force"][ROWS])
            new = new[:, :LEGACY_STATE_DIM]
        assert new.shape == ref.shape, f"{episode} {key}: shape {new.shape}, was {ref.shape}"
        bad = ~np.isclose(new, ref, rtol=1e-9, atol=1e-12, equal_nan=True)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            pytest.fail(f"{episode} {key}: frame {ROWS[row]}, column {col}: {new[row, col]!r}, "
                        f"was {ref[row, col]!r} ({int(bad.any(axis=1).sum())} of "
                        f"{len(ROWS)} frames compared differ)")
