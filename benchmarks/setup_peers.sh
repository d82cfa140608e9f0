#!/usr/bin/env bash
# Peer environments for the benchmarks, in venvs of their own (they pin other versions).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
command -v pyenv >/dev/null && PY="env PYENV_VERSION=3.12.1 python3" || true
if [ ! -x .bench/aloha/bin/python ]; then
  $PY -m venv .bench/aloha
  .bench/aloha/bin/pip install -q gym-aloha
fi
