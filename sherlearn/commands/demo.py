"""``sherlearn demo``: the scripted surgeon on the simulated pair (the default command)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from sherlearn.commands._args import check_output_folder, positive_int, seed

DEFAULT_OUTPUT = Path("outputs/demo")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "demo", help="run the scripted surgeon on the simulated pair and show what happened",
        description="Run the scripted surgeon through seeded vessel-following trials on the "
        "simulated SHER pair, with the safety layer in the loop; print a table per trial and "
        "write a sclera-force plot.",
    )
    p.add_argument("--episodes", type=positive_int, default=3, help="number of trials (default 3)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first trial (default 0)")
    p.add_argument("--safety", default="barrier", choices=["barrier", "paper", "off"],
                   help="safety-layer mode (default barrier)")
    p.add_argument("--output", type=Path, default=None,
                   help="folder for summary.json and forces.png (default outputs/demo, "
                   "replaced on each run; a folder you name is not overwritten without --force)")
    p.add_argument("--force", action="store_true",
                   help="overwrite what --output already holds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    output = args.output or DEFAULT_OUTPUT
    check_output_folder(output, "--output", force=args.force or args.output is None)
    import gymnasium as gym
    from tqdm import tqdm

    import sherlearn.env  # noqa: F401 - registers the environment
    from sherlearn.errors import ConfigError
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    if args.episodes < 1:  # for callers that build args themselves
        raise ConfigError("--episodes must be >= 1")
    env = gym.make("sherlearn/VesselFollowing-v0", safety=args.safety).unwrapped
    policy = ScriptedSurgeon()
    rows, traces = [], []
    print(f"{'seed':>5} {'success':>8} {'time_s':>7} {'right_max_mN':>13} {'left_max_mN':>12}  order")
    for k in tqdm(range(args.episodes), desc="trials", leave=False):
        seed = args.seed + k
        ep = run_episode(env, policy, seed=seed)
        a = ep.arrays()
        tr = np.column_stack([a["time_s"], a["true_sclera_force"] * 1e3])  # t, R Fx Fy, L Fx Fy
        row = {
            "seed": seed, "success": ep.success, "time_s": round(ep.completion_time_s, 2),
            "right_max_mN": float(np.hypot(tr[:, 1], tr[:, 2]).max()),
            "left_max_mN": float(np.hypot(tr[:, 3], tr[:, 4]).max()),
            "order": list(ep.vessel_order),
        }
        rows.append(row)
        traces.append(tr)
        tqdm.write(f"{seed:>5} {str(row['success']):>8} {row['time_s']:>7.2f} "
                   f"{row['right_max_mN']:>13.1f} {row['left_max_mN']:>12.1f}  "
                   f"{' > '.join(row['order'])}")
    output.mkdir(parents=True, exist_ok=True)
    (output / "summary.json").write_text(json.dumps(rows, indent=2))
    _plot(traces, output / "forces.png")
    ok = sum(r["success"] for r in rows)
    print(f"{ok}/{len(rows)} trials completed; summary and force plot in {output}/")
    return 0


def _plot(traces: list[np.ndarray[Any, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for tr in traces:
        axes[0].plot(tr[:, 0], np.hypot(tr[:, 1], tr[:, 2]), lw=0.8)
        axes[1].plot(tr[:, 0], np.hypot(tr[:, 3], tr[:, 4]), lw=0.8)
    for ax, name in zip(axes, ("right (dominant)", "left (non-dominant)"), strict=True):
        ax.axhline(120, color="r", ls="--", lw=0.8, label="120 mN limit")
        ax.axhline(100, color="orange", ls=":", lw=0.8, label="100 mN AFC threshold")
        ax.set_ylabel("|F_s| [mN]")
        ax.set_title(name, fontsize=9)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
