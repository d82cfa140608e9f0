"""BC training throughput on 2 CPUs (samples per second), next to lerobot's ACT on the same data.

    dataset (recorded here, or --dataset) -> sherlearn.train.loop.fit
        ours: BC (MLP 256x3, batch 256), in-memory window sampling
        peer: lerobot's ACTPolicy, forward/backward with its own loss, same data and sampler,
              sherlearn's CPU-sized ACT (dim_model 128, chunk 20), batch 256
        data: sherlearn's window sampler vs lerobot's LeRobotDataset + DataLoader with
              delta_timestamps (what lerobot's trainer reads through), frames/s

Under ~2 minutes. Run: ``HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/train_throughput.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from _common import line, machine  # noqa: E402


def _rate(learner: object, batch: int, steps: int, warm: int = 3) -> float:
    from sherlearn.train.config import TrainConfig
    from sherlearn.train.loop import fit

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(steps=warm, batch_size=batch, warmup_steps=0)
        fit(learner, cfg, tmp, progress=False)  # type: ignore[arg-type]
        cfg = TrainConfig(steps=warm + steps, batch_size=batch, warmup_steps=0)
        res = fit(learner, cfg, tmp, resume=True, progress=False)  # type: ignore[arg-type]
    return res.samples_per_s


def _lerobot_loader_rate(root: Path, batch: int, batches: int) -> float:
    from sherlearn.train.data import open_dataset

    ds0 = open_dataset(root)
    fps = ds0.fps
    from sherlearn.record import load_dataset

    ds = load_dataset(root, delta_timestamps={"action": [i / fps for i in range(20)]})
    loader = torch.utils.data.DataLoader(ds, batch_size=batch, shuffle=True, num_workers=0)
    it = iter(loader)
    next(it)
    t0 = time.perf_counter()
    n = 0
    for _ in range(batches):
        b = next(it)
        n += b["action"].shape[0]
    return n / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, help="a recorded dataset (default: record 2 x 5 s)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (default 2 = 2 CPUs)")
    ap.add_argument("--steps", type=int, default=100, help="timed BC steps (default 100)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from sherlearn.train.bc import BCLearner
    from sherlearn.train.data import load_columns
    from sherlearn.train.lerobot import LerobotLearner

    print(f"machine: {machine()}; torch threads {args.threads}")
    with tempfile.TemporaryDirectory() as tmp:
        root = args.dataset
        if root is None:
            from _policy_data import record_scripted

            t0 = time.perf_counter()
            root = record_scripted(Path(tmp) / "demos", [0, 1], time_limit_s=5.0)
            print(f"recorded 2 x 5 s of scripted demonstrations in {time.perf_counter() - t0:.1f} s")
        cols = load_columns(root)
        print(f"dataset: {cols.num_frames} frames, {cols.num_episodes} episodes")
        torch.manual_seed(0)
        ours = _rate(BCLearner(cols), 256, args.steps)
        act = LerobotLearner.create("act", cols)
        peer = _rate(act, 256, 4)
        print(line("bc training", ours, peer, "samples/s", "lerobot ACTPolicy (dim 128, chunk 20) "
                   "forward+backward, same data and batch 256"))
        learner = BCLearner(cols)
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        for _ in range(200):
            learner.sample(rng, 256)
        ours_data = 200 * 256 / (time.perf_counter() - t0)
        peer_data = _lerobot_loader_rate(root, 64, 6)
        print(line("training data", ours_data, peer_data, "frames/s", "LeRobotDataset + "
                   "DataLoader with a 20-step action window (lerobot's trainer path)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
