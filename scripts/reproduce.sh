#!/usr/bin/env bash
# Installs everything (scripts/setup.sh), then runs the main job: the paper's experiments in
# simulation, written to results/ (figures, CSV logs, Table I, summary.json, report.md).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
. .venv/bin/activate
mpic reproduce --out results "$@"
