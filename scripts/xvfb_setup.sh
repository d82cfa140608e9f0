#!/usr/bin/env bash
# Debian's Xvfb (a virtual X server) and x11-utils (xwininfo) for the test that opens
# `sherlearn teleop`'s real viewer window and screenshots it (tests/test_teleop_window.py).
# Idempotent; quick when already there. SHERLEARN_SKIP_XVFB=1 skips it (that test then skips).
set -euo pipefail
[ "${SHERLEARN_SKIP_XVFB:-0}" = "1" ] && exit 0
if command -v Xvfb >/dev/null 2>&1 && command -v xwininfo >/dev/null 2>&1; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "xvfb_setup.sh: no apt-get; install Xvfb and xwininfo by hand for the viewer test" >&2
  exit 0
fi
. "$(dirname "$0")/apt_install.sh"
apt_install xvfb x11-utils
