#!/usr/bin/env bash
# Set up (scripts/setup.sh) and run the main job on the embedded default:
# the scripted surgeon on the simulated SHER pair, safety layer in barrier mode.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1
exec .venv/bin/sherlearn "$@"
