#!/usr/bin/env bash
# FFmpeg's shared libraries for torchcodec, lerobot's default video decoder: without them lerobot
# prints torchcodec's ~80-line traceback at every video dataset load and falls back to pyav.
# The torchcodec wheel (0.11) carries builds for FFmpeg majors 4-8 and loads the first whose
# libraries are found; Debian 12's FFmpeg is 5.1 (libavutil57, libavcodec59, ...), dav1d decodes
# the AV1 that lerobot writes. Installs the libraries only (not the ffmpeg program), from
# Debian's packages, when torchcodec cannot load yet. Idempotent: quick when already there.
# SHERLEARN_SKIP_FFMPEG=1 skips it (decoding then falls back to pyav; tests/test_video_decoder.py
# skips).
set -euo pipefail
cd "$(dirname "$0")/.."
[ "${SHERLEARN_SKIP_FFMPEG:-0}" = "1" ] && exit 0
PY=.venv/bin/python
[ -x "$PY" ] || { echo "ffmpeg_setup.sh: run scripts/setup.sh first (no .venv)" >&2; exit 1; }
torchcodec_loads() {
  "$PY" -c 'import torchcodec.decoders' >/dev/null 2>&1
}
torchcodec_loads && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "ffmpeg_setup.sh: no apt-get; install FFmpeg 4-8's shared libraries by hand (torchcodec" \
       "needs them) or set SHERLEARN_SKIP_FFMPEG=1" >&2
  exit 0
fi
. scripts/apt_install.sh
apt_install libavutil57 libavcodec59 libavformat59 libavdevice59 libavfilter8 libswscale6 \
  libswresample4
if ! torchcodec_loads; then
  echo "ffmpeg_setup.sh: torchcodec still does not load from $PY after installing FFmpeg 5's" \
       "libraries; see: $PY -c 'import torchcodec.decoders'" >&2
  exit 1
fi
