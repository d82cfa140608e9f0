"""``sherlearn demo``: the scripted surgeon on the simulated pair (the default command)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from sherlearn.commands._args import add_safety_argument, check_output_folder, positive_int, seed
from sherlearn.params import AFC_THRESHOLD_N, SCLERA_LIMIT_N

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
    add_safety_argument(p)
    p.add_argument("--output", type=Path, default=None,
                   help="folder for summary.json and forces.png (default outputs/demo, "
                   "replaced on each run; a folder you name is not overwritten without --force)")
    p.add_argument("--force", action="store_true",
                   help="overwrite what --output already holds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    output = args.output or DEFAULT_OUTPUT
    check_output_folder(output, "--output", force=args.force or args.output is None)
    from sherlearn.errors import ConfigError

    if args.episodes < 1:  # for callers that build args themselves
        raise ConfigError("--episodes must be >= 1")
    rows, traces = _trials(args.safety, args.seed, args.episodes)
    output.mkdir(parents=True, exist_ok=True)
    (output / "summary.json").write_text(json.dumps(rows, indent=2))
    _plot(traces, output / "forces.png")
    ok = sum(r["success"] for r in rows)
    print(f"{ok}/{len(rows)} trials completed; summary and force plot in {output}/")
    return 0


def _trials(safety: str, first_seed: int, episodes: int
            ) -> tuple[list[dict[str, Any]], list[np.ndarray[Any, Any]]]:
    """The scripted surgeon's trials through the episode runner: a row and a force trace
    (t, right Fx Fy, left Fx Fy in mN) each, the row printed as it ends."""
    from tqdm import tqdm

    from sherlearn.env.factory import EnvConfig, make_env
    from sherlearn.robot.runner import run_episode
    from sherlearn.teleop.scripted import ScriptedSurgeon

    env = make_env(EnvConfig(safety=safety))
    policy = ScriptedSurgeon()
    rows, traces = [], []
    print(f"{'seed':>5} {'success':>8} {'time_s':>7} {'right_max_mN':>13} {'left_max_mN':>12}  order")
    for k in tqdm(range(episodes), desc="trials", leave=False):
        seed = first_seed + k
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
    return rows, traces


def _plot(traces: list[np.ndarray[Any, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for tr in traces:
        axes[0].plot(tr[:, 0], np.hypot(tr[:, 1], tr[:, 2]), lw=0.8)
        axes[1].plot(tr[:, 0], np.hypot(tr[:, 3], tr[:, 4]), lw=0.8)
    for ax, name in zip(axes, ("right (dominant)", "left (non-dominant)"), strict=True):
        limit, afc = SCLERA_LIMIT_N * 1e3, AFC_THRESHOLD_N * 1e3
        ax.axhline(limit, color="r", ls="--", lw=0.8, label=f"{limit:g} mN limit")
        ax.axhline(afc, color="orange", ls=":", lw=0.8, label=f"{afc:g} mN AFC threshold")
        ax.set_ylabel("|F_s| [mN]")
        ax.set_title(name, fontsize=9)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
