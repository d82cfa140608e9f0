#!/usr/bin/env bash
# Set up everything sherlearn needs on a fresh machine, idempotently:
# a Python 3.12 virtual environment in .venv with sherlearn and its dev tools installed.
# Then Debian's ROS 1 for the real-robot path (scripts/ros_setup.sh), Chromium for the HTML
# report test (scripts/browser_setup.sh), FFmpeg's libraries for torchcodec, lerobot's default
# video decoder (scripts/ffmpeg_setup.sh), and Xvfb for the viewer-window test
# (scripts/xvfb_setup.sh); each can be skipped, see those scripts.
set -euo pipefail
cd "$(dirname "$0")/.."
find_python() {
  for cand in "python3.12" "python3"; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info[:2] >= (3, 12)' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  if command -v pyenv >/dev/null 2>&1; then
    for v in $(pyenv versions --bare 2>/dev/null | grep -E '^3\.1[2-9]' || true); do
      echo "env PYENV_VERSION=$v python3"; return 0
    done
  fi
  echo "sherlearn needs Python >= 3.12 (lerobot 0.6.1 does); install it and retry" >&2
  return 1
}
if [ ! -x .venv/bin/python ]; then
  PY=$(find_python)
  $PY -m venv .venv
fi
# lerobot finds plugins by distribution name: the code-less distributions in plugins/ carry the
# names of sherlearn's lerobot_robot_sher, lerobot_teleoperator_sher and lerobot_env_sher
PLUGINS="lerobot_robot_sher lerobot_teleoperator_sher lerobot_env_sher"
if ! .venv/bin/python -c 'import sherlearn, lerobot, mujoco, pytest' >/dev/null 2>&1 \
   || ! .venv/bin/python -c "import importlib.metadata as m; [m.distribution(n) for n in '$PLUGINS'.split()]" >/dev/null 2>&1 \
   || [ pyproject.toml -nt .venv/.sherlearn-installed ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -e ".[dev]"
  .venv/bin/python -m pip install -q --no-deps $(printf './plugins/%s ' $PLUGINS)
  touch .venv/.sherlearn-installed
fi
if [ -f scripts/ros_setup.sh ]; then
  bash scripts/ros_setup.sh
fi
bash scripts/browser_setup.sh
bash scripts/ffmpeg_setup.sh
bash scripts/xvfb_setup.sh
