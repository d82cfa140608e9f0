"""Recording throughput: state-only 30 s episodes (3000 frames at 100 Hz) into a LeRobot v3.0
dataset, ours (sherlearn.record.EpisodeWriter) beside lerobot's bare LeRobotDataset in the same
run, on the same frames.

- ours: ``add_frame`` x 3000 + ``save_episode``, which includes what makes it crash-safe:
  closing the episode's parquet files + commit after every episode (state-only: one file per
  episode, the same ``LeRobotDataset`` goes on, no reopen; the "reopen" line shows what is
  left of one); ``fast_save`` skips lerobot's ``embed_images`` and hands
  ``Dataset.from_dict`` Arrow columns (no images here).
- peer: ``LeRobotDataset.create`` + ``add_frame`` x 3000 + ``save_episode`` per episode, one
  ``finalize`` at the end (a kill loses every episode of the session).
- also shown: ours with ``fast_save=False`` (lerobot's own save path, still crash-safe).

Also, ``sherlearn record`` end to end (simulated pair, scripted surgeon, safety layer, full-rate
MCAP log, dataset; 2 episodes) beside the closed loop alone on the same seeds (``env.step`` and the
operator, nothing recorded): what recording adds to a session.

Figures (DESIGN.md section 6: >= 50x real time; saving a 30 s episode <= 0.5 s):
  write_fps            frames written per second over the whole write (add + save [+ reopen])
  realtime_factor      write_fps / 100 Hz
  save_30s_episode_s   seconds from the last add_frame to the episode being on disk

    .venv/bin/python benchmarks/record_throughput.py [--episodes 3]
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
os.environ.setdefault("HF_DATASETS_DISABLE_PROGRESS_BARS", "1")  # lerobot re-enables them
sys.path.insert(0, str(Path(__file__).parent))
from _common import line, machine  # noqa: E402

from sherlearn.params import CONTROL_RATE_HZ  # noqa: E402

RATE_HZ = float(CONTROL_RATE_HZ)
FRAMES = 30 * CONTROL_RATE_HZ  # 30 s at the control rate


def make_frames(n: int) -> list[dict[str, np.ndarray]]:
    from sherlearn.features import FEATURES

    rng = np.random.default_rng(0)
    return [{f.key: rng.standard_normal(f.dim).astype(np.float32) for f in FEATURES}
            for _ in range(n)]


class Clock:
    """Wall-clock and process-CPU seconds side by side (CPU time is what the work costs when
    other processes share the cores; on an idle machine the two agree)."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def lap(self) -> tuple[float, float]:
        w, c = time.perf_counter(), time.process_time()
        out = (w - self.wall, c - self.cpu)
        self.wall, self.cpu = w, c
        return out


def ours(root: Path, frames: list[dict[str, np.ndarray]], episodes: int,
         fast_save: bool = True) -> dict[str, float]:
    """Write fps, median save and reopen seconds; wall and CPU."""
    from sherlearn.record import EpisodeWriter

    # prefetch off: nothing else runs here to overlap the reopen with, so its full cost counts
    w = EpisodeWriter.create(root, "bench/ours", fast_save=fast_save, prefetch=False)
    total, saves, reopens = np.zeros(2), [], []
    for ep in range(episodes):
        clock = Clock()
        w.add_frame(frames[0], "bench")  # the first frame reopens the dataset (after ep 0)
        reopen = np.array(clock.lap())
        for fr in frames[1:]:
            w.add_frame(fr, "bench")
        add = np.array(clock.lap())
        w.save_episode({"seed": ep})
        save = np.array(clock.lap())
        total += reopen + add + save
        saves.append(save)
        if ep:
            reopens.append(reopen)
    w.finalize()
    n = episodes * len(frames)
    med_save = np.median(saves, axis=0)
    med_reopen = np.median(reopens, axis=0) if reopens else np.zeros(2)
    return {"fps": n / total[0], "fps_cpu": n / total[1], "save": med_save[0],
            "save_cpu": med_save[1], "reopen": med_reopen[0], "reopen_cpu": med_reopen[1]}


def peer(root: Path, frames: list[dict[str, np.ndarray]], episodes: int) -> dict[str, float]:
    """lerobot bare: write fps, median save seconds; wall and CPU."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from sherlearn.features import lerobot_features

    ds = LeRobotDataset.create(repo_id="bench/peer", fps=CONTROL_RATE_HZ, root=root,
                               features=lerobot_features(), robot_type="sher_pair",
                               use_videos=False)
    total, saves = np.zeros(2), []
    for _ in range(episodes):
        clock = Clock()
        for fr in frames:
            ds.add_frame({**fr, "task": "bench"})
        add = np.array(clock.lap())
        ds.save_episode()
        save = np.array(clock.lap())
        total += add + save
        saves.append(save)
    clock = Clock()
    ds.finalize()
    total += np.array(clock.lap())
    n = episodes * len(frames)
    med = np.median(saves, axis=0)
    return {"fps": n / total[0], "fps_cpu": n / total[1], "save": med[0], "save_cpu": med[1]}


def session(tmp: Path, episodes: int = 2) -> tuple[float, float]:
    """Ticks/s of ``record_session`` (wall clock, whole call) and of the bare closed loop."""
    from sherlearn.env.factory import make_env
    from sherlearn.record import load_dataset
    from sherlearn.record.session import RecordConfig, record_session
    from sherlearn.teleop.scripted import ScriptedSurgeon

    cfg = RecordConfig(root=tmp / "session", episodes=episodes, progress=False, keyboard=False,
                       log_path=tmp / "session.mcap")
    t0 = time.perf_counter()
    record_session(cfg, ScriptedSurgeon())
    rec_s = time.perf_counter() - t0
    ticks = len(load_dataset(cfg.root))
    env = make_env(safety=cfg.safety, time_limit_s=cfg.episode_time_s)
    op = ScriptedSurgeon()  # cfg.operator: the scripted surgeon
    t0, bare_ticks = time.perf_counter(), 0
    for seed in range(episodes):  # the seeds record_session used: cfg.seed + episode index
        obs, _ = env.reset(seed=cfg.seed + seed)
        if callable(getattr(op, "reset", None)):
            op.reset()
        while True:
            obs, _, term, trunc, _ = env.step(op(obs))
            bare_ticks += 1
            if term or trunc:
                break
    return ticks / rec_s, bare_ticks / (time.perf_counter() - t0)


def main() -> int:
    import warnings

    warnings.filterwarnings("ignore", message="Cannot enable progress bars")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2, help="30 s episodes per writer")
    args = ap.parse_args()
    logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
    import datasets

    datasets.disable_progress_bars()
    frames = make_frames(FRAMES)
    tmp = Path(tempfile.mkdtemp(prefix="record_bench_"))
    try:
        # warm-up (imports, first-call costs) for both writers, not timed
        ours(tmp / "warm_ours", frames[:50], 1)
        peer(tmp / "warm_peer", frames[:50], 1)
        o = ours(tmp / "ours", frames, args.episodes)
        p = peer(tmp / "peer", frames, args.episodes)
        s = ours(tmp / "ours_stock", frames, 1, fast_save=False)
        rec_rate, loop_rate = session(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"# {args.episodes} x {FRAMES}-frame state-only episodes; {machine()}")
    peer_name = "lerobot 0.6.1 LeRobotDataset add_frame/save_episode, finalize once"
    print(f"# peer: {peer_name}")
    for sfx, what in (("", "wall clock"), ("_cpu", "process CPU time")):
        print(f"# {what}")
        print(line(f"write_fps{sfx}", o["fps" + sfx], p["fps" + sfx], "frames/s, higher is "
                   "better", "lerobot bare"))
        print(line(f"realtime_factor{sfx}", o["fps" + sfx] / RATE_HZ, p["fps" + sfx] / RATE_HZ,
                   f"x real time at {CONTROL_RATE_HZ} Hz, target >= 50", "lerobot bare"))
        print(line(f"save_30s_episode_s{sfx}", o["save" + sfx], p["save" + sfx],
                   "s incl. our finalize+commit, lower is better, target <= 0.5",
                   "lerobot bare"))
        print(f"#   ours: time to first frame of each next episode (reopen) "
              f"{o['reopen' + sfx]:.3f} s, inside write_fps{sfx}")
        print(line(f"write_fps_without_fast_save{sfx}", s["fps" + sfx], p["fps" + sfx],
                   "frames/s; ours with lerobot's own from_dict + embed_images", "lerobot bare"))
        print(line(f"save_30s_episode_s_without_fast_save{sfx}", s["save" + sfx],
                   p["save" + sfx], "s; ours with lerobot's own from_dict + embed_images", "lerobot bare"))
    print(line("sherlearn record end to end vs the closed loop alone", rec_rate / RATE_HZ,
               loop_rate / RATE_HZ, "x real time (sim, safety, MCAP log, dataset)",
               "env.step + scripted operator, nothing recorded"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
