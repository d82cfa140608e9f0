"""Small datasets for the policy and training tests, written through the recorder."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

import sherlearn.env  # noqa: F401 - registers the environment
from sherlearn.params import CONTROL_RATE_HZ
from sherlearn.record import EpisodeWriter
from sherlearn.robot.runner import run_episode
from sherlearn.teleop.scripted import ScriptedSurgeon


def record_scripted(root: Path, seeds: list[int], time_limit_s: float = 60.0) -> Path:
    """Scripted-surgeon episodes (barrier mode) as a LeRobot dataset at ``root``."""
    env = gym.make("sherlearn/VesselFollowing-v0", safety="barrier",
                   time_limit_s=time_limit_s).unwrapped
    writer = EpisodeWriter.create(root, fps=CONTROL_RATE_HZ, use_video=False, checkpoint_every=len(seeds))
    surgeon = ScriptedSurgeon()
    try:
        for seed in seeds:
            frames: list[dict] = []
            trace = run_episode(env, surgeon, seed=seed, on_frame=lambda f, _i, fr=frames: fr.append(f))
            for f in frames:
                writer.add_frame(f, trace.task)
            writer.save_episode({"seed": seed, "operator": "scripted"})
    finally:
        writer.finalize()
    return root
