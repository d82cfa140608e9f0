"""Many episodes: writing them, then loading the dataset, ours (one parquet file per episode, for
crash safety) beside lerobot's bare writer (one file, finalized once) on the same frames.

N state-only episodes of 300 frames each (3 s at 100 Hz). Figures:
  write_s        add_frame x all + save_episode per episode (+ ours: commit per episode)
  first_load_s   ``LeRobotDataset(repo_id, root=...)`` the first time: ``datasets`` builds its
                 Arrow cache from the parquet files (ours: 2N files, lerobot's: 2)
  cached_load_s  the same call again (cache built)

    .venv/bin/python benchmarks/dataset_files.py [--episodes 60]
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")
sys.path.insert(0, str(Path(__file__).parent))
from _common import line, machine  # noqa: E402

from sherlearn.params import CONTROL_RATE_HZ  # noqa: E402

FRAMES = 3 * CONTROL_RATE_HZ  # 3 s at the control rate


def frames() -> list[dict[str, np.ndarray]]:
    from sherlearn.features import FEATURES

    rng = np.random.default_rng(0)
    return [{f.key: rng.standard_normal(f.dim).astype(np.float32) for f in FEATURES}
            for _ in range(FRAMES)]


def write_ours(root: Path, rows: list[dict[str, np.ndarray]], episodes: int) -> float:
    from sherlearn.record import EpisodeWriter

    t0 = time.perf_counter()
    w = EpisodeWriter.create(root, "bench/ours")
    for ep in range(episodes):
        for fr in rows:
            w.add_frame(fr, "bench")
        w.save_episode({"seed": ep})
    w.finalize()
    return time.perf_counter() - t0


def write_bare(root: Path, rows: list[dict[str, np.ndarray]], episodes: int) -> float:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sherlearn.features import lerobot_features

    t0 = time.perf_counter()
    ds = LeRobotDataset.create(repo_id="bench/bare", fps=CONTROL_RATE_HZ, root=root,
                               features=lerobot_features(), robot_type="sher_pair",
                               use_videos=False)
    for _ in range(episodes):
        for fr in rows:
            ds.add_frame({**fr, "task": "bench"})
        ds.save_episode()
    ds.finalize()
    return time.perf_counter() - t0


def loads(root: Path, repo_id: str, episodes: int) -> tuple[float, float]:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = []
    for _ in range(2):
        t0 = time.perf_counter()
        ds = LeRobotDataset(repo_id, root=root)
        assert ds.num_episodes == episodes and len(ds) == episodes * FRAMES
        out.append(time.perf_counter() - t0)
    return out[0], out[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=60, help="episodes per writer (>= 1)")
    args = ap.parse_args()
    if args.episodes < 1:
        ap.error(f"--episodes must be >= 1, got {args.episodes}")
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    import datasets

    datasets.disable_progress_bars()
    rows = frames()
    tmp = Path(tempfile.mkdtemp(prefix="dataset_files_"))
    cache = tmp / "hf_cache"  # a fresh datasets cache, so the first load is a first load
    os.environ["HF_DATASETS_CACHE"] = str(cache)
    datasets.config.HF_DATASETS_CACHE = cache
    try:
        write_ours(tmp / "warm_ours", rows[:20], 1)  # imports and first-call costs, untimed
        write_bare(tmp / "warm_bare", rows[:20], 1)
        n = args.episodes
        w_ours = write_ours(tmp / "ours", rows, n)
        w_bare = write_bare(tmp / "bare", rows, n)
        files = len(list((tmp / "ours").rglob("*.parquet")))
        l_ours = loads(tmp / "ours", "bench/ours", n)
        l_bare = loads(tmp / "bare", "bench/bare", n)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"# {args.episodes} x {FRAMES}-frame state-only episodes; {machine()}")
    print(f"# ours: {files} parquet files (data, episode metadata, tasks)")
    peer = "lerobot 0.6.1 bare writer, one file, finalize once"
    print(line("write_s", w_ours, w_bare, "s, lower is better", peer))
    print(line("first_load_s", l_ours[0], l_bare[0], "s, lower is better", peer))
    print(line("cached_load_s", l_ours[1], l_bare[1], "s, lower is better", peer))
    return 0


if __name__ == "__main__":
    sys.exit(main())
