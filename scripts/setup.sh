#!/usr/bin/env bash
# Creates .venv at the repository root, installs every dependency from PyPI and builds mpic.
# Usage: bash scripts/setup.sh   (idempotent; set MPIC_EDITABLE=1 for an editable install)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
# build requirements first (the build runs without isolation to reuse them)
python -m pip install -q -r requirements.txt
# mpic with every extra and the test tools (pip install . alone is the controller: numpy only)
if [ "${MPIC_EDITABLE:-0}" = "1" ]; then
  python -m pip install -q --no-build-isolation -e ".[all,test]"
else
  python -m pip install -q --no-build-isolation ".[all,test]"
fi
# the viewer's tests need a virtual display and a screen dump (Xvfb, xwd) and, for the page, a
# headless browser (CI only): installed quietly when missing and apt-get can (as root)
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  pkgs=""
  command -v Xvfb >/dev/null 2>&1 || pkgs="$pkgs xvfb"
  command -v xwd >/dev/null 2>&1 || pkgs="$pkgs x11-apps"
  if [ "${CI:-}" = "true" ] && ! command -v chromium >/dev/null 2>&1; then pkgs="$pkgs chromium"; fi
  if [ -n "$pkgs" ]; then
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs; } \
      >/dev/null 2>&1 || echo "setup: could not install$pkgs (the viewer's tests that need them skip)"
  fi
fi
python -c "import mpic; print('mpic', mpic.__version__, 'installed in', mpic.__file__)"
