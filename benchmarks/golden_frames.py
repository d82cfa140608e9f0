"""Seeded episodes, every frame kept, to show that a change preserves behaviour bit for bit.

Records the scripted surgeon and one operator model per mode (BMAT, BMAC; standing), two seeds
each, in the given safety modes, and saves every observation and reward to an ``.npz``; with
``--compare OTHER.npz`` it reports, per episode, whether the frames are identical.

    .venv/bin/python benchmarks/golden_frames.py --out before.npz [--safety paper barrier]
    # change the code, then
    .venv/bin/python benchmarks/golden_frames.py --out after.npz --compare before.npz

Used on 2026-12-15 to check that paper mode was untouched by the barrier's guards and the day's
other changes: 6 episodes, 13,943 frames, every observation and reward identical between
ea81489 and main (observation.environment_state, added that day, not compared).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sherlearn.features import LEGACY_STATE_DIM


def record(safety: str, name: str, seed: int, max_frames: int | None = None
           ) -> dict[str, np.ndarray]:
    """One seeded episode (or its first ``max_frames`` frames), every frame kept."""
    from sherlearn.env.factory import make_env
    from sherlearn.teleop.operators import make_operator
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env(safety=safety)
    pol = ScriptedSurgeon() if name == "scripted" else make_operator(name, "standing", seed=seed)
    obs, _ = env.reset(seed=seed)
    if hasattr(pol, "reset"):
        pol.reset()
    frames: dict[str, list[np.ndarray]] = {}
    done = False
    while not done and (max_frames is None or len(frames.get("reward", ())) < max_frames):
        if hasattr(pol, "before_step"):
            pol.before_step(env)
        obs, reward, term, trunc, info = env.step(pol(obs))
        done = term or trunc
        extra = {"reward": np.atleast_1d(reward),
                 "info.true_sclera_force": np.concatenate(
                     [info["true_sclera_force"][a] for a in ("right", "left")]),
                 "info.time_s": np.atleast_1d(info["time_s"]),
                 **info["safety"].features()}
        for k, v in {**obs, **extra}.items():
            frames.setdefault(k, []).append(np.asarray(v).ravel())
    return {k: np.array(v) for k, v in frames.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="the .npz to write")
    ap.add_argument("--safety", nargs="+", default=["paper", "barrier"],
                    choices=["paper", "barrier", "off"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--compare", help="an .npz written before, to compare with")
    args = ap.parse_args(argv)
    episodes = {f"{s}-{n}-{seed}": record(s, n, seed) for s in args.safety
                for n in ("scripted", "bmat", "bmac") for seed in args.seeds}
    np.savez(args.out, **{f"{e}/{k}": v for e, d in episodes.items() for k, v in d.items()})
    n = sum(len(d["reward"]) for d in episodes.values())
    print(f"{len(episodes)} episodes, {n} frames -> {args.out}")
    if args.compare:
        old = np.load(args.compare)
        same = 0
        for e, d in episodes.items():
            keys = [k for k in d if f"{e}/{k}" in old]  # keys added since are not compared
            ok = bool(keys) and all(_same(k, old[f"{e}/{k}"], d[k]) for k in keys)
            same += ok
            new = sorted(set(d) - set(keys))
            print(f"{e}: {'identical' if ok else 'DIFFERENT'} ({len(d['reward'])} frames, "
                  f"{len(keys)} keys" + (f"; new, not compared: {', '.join(new)}" if new else "")
                  + ")")
        print(f"{same}/{len(episodes)} episodes identical")
        return 0 if same == len(episodes) else 1
    return 0


def _same(key: str, old: np.ndarray, new: np.ndarray) -> bool:
    """Identical frames; an ``observation.state`` recorded before the sclera force was appended
    to it (29 columns) is compared on those columns."""
    if key == "observation.state" and old.shape[1:] == (LEGACY_STATE_DIM,) != new.shape[1:]:
        new = new[:, :LEGACY_STATE_DIM]
    return old.shape == new.shape and np.array_equal(old, new, equal_nan=True)


if __name__ == "__main__":
    sys.exit(main())
