"""A ``--video`` recording decodes with lerobot's default decoder, torchcodec, in a user's own
script: FFmpeg's shared libraries come from scripts/ffmpeg_setup.sh. Without them lerobot prints
torchcodec's ~80-line traceback on stderr at the load and falls back to pyav."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# A user's script: plain lerobot, nothing of sherlearn's (sherlearn's own loader quietens
# lerobot's logger, which would hide the traceback this test looks for). The two decoders are
# wrapped to count their calls; the frame is decoded by both to compare them.
USER_SCRIPT = """
import sys
import lerobot.datasets.video_utils as vu
from lerobot.datasets.lerobot_dataset import LeRobotDataset

calls = {"torchcodec": 0, "pyav": 0}
def counting(name, fn):
    def wrapped(*args, **kwargs):
        calls[name] += 1
        return fn(*args, **kwargs)
    return wrapped
pyav = vu.decode_video_frames_pyav
vu.decode_video_frames_torchcodec = counting("torchcodec", vu.decode_video_frames_torchcodec)
vu.decode_video_frames_pyav = counting("pyav", pyav)

ds = LeRobotDataset("sherlearn/demos", root=sys.argv[1])
item = ds[5]
img = item["observation.images.microscope"]
path = ds.root / ds.meta.get_video_file_path(0, "observation.images.microscope")
ref = pyav(path, [float(item["timestamp"])], 1e-3)[0]
print("backend", ds._video_backend)
print("calls", calls["torchcodec"], calls["pyav"])
print("frame", tuple(img.shape), float(img.max()), float((img - ref).abs().mean()))
"""


def _run(args: list[str], timeout_s: float) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=timeout_s)


def test_a_video_recording_loads_with_torchcodec_and_no_traceback(tmp_path: Path) -> None:
    if os.environ.get("SHERLEARN_SKIP_FFMPEG") == "1":
        pytest.skip("SHERLEARN_SKIP_FFMPEG=1: scripts/ffmpeg_setup.sh installed no FFmpeg")
    root = tmp_path / "video"
    rec = _run([sys.executable, "-m", "sherlearn", "record", "--root", str(root), "--video",
                "--video-size", "48", "48", "--fps", "50", "--episode-time-s", "0.3",
                "--no-log", "--no-progress", "--no-keyboard"], 150)
    if rec.returncode == 2 and "offscreen rendering failed" in rec.stderr:
        pytest.skip("no EGL offscreen rendering on this machine: no video to decode")
    assert rec.returncode == 0, rec.stderr[-2000:]

    load = _run([sys.executable, "-c", USER_SCRIPT, str(root)], 150)
    assert load.returncode == 0, load.stderr[-3000:]
    assert "Traceback" not in load.stderr, (
        "lerobot printed a traceback at the load (is FFmpeg missing? run "
        "scripts/ffmpeg_setup.sh):\n" + load.stderr[-3000:])
    assert "Falling back to 'pyav'" not in load.stderr, load.stderr[-3000:]
    out = dict(line.split(" ", 1) for line in load.stdout.splitlines())
    assert out["backend"] == "torchcodec"
    assert out["calls"] == "1 0"  # the frame came from torchcodec, none from pyav
    shape, peak, diff = out["frame"].rsplit(" ", 2)
    assert shape == "(3, 48, 48)" and float(peak) > 0.1
    assert float(diff) < 2 / 255  # the same picture as pyav's decode of that frame
