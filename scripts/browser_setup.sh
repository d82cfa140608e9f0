#!/usr/bin/env bash
# Debian's Chromium for the test that opens the report's HTML page in a real headless browser.
# Idempotent; quick when already there. SHERLEARN_SKIP_BROWSER=1 skips it (that test then skips).
set -euo pipefail
[ "${SHERLEARN_SKIP_BROWSER:-0}" = "1" ] && exit 0
if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "browser_setup.sh: no apt-get; install Chromium by hand for the HTML report test" >&2
  exit 0
fi
. "$(dirname "$0")/apt_install.sh"
apt_install chromium
