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
python -c "import mpic; print('mpic', mpic.__version__, 'installed in', mpic.__file__)"
