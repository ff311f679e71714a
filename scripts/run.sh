#!/usr/bin/env bash
# Sets up whatever is missing (scripts/setup.sh), then runs the main job: the paper's simulation case
# through the three-process graph (RTHT-RLT and conventional RTHT) plus the pure-numerical reference,
# writing results/paper-simulation/ (histories, metrics.json) and printing the summary table.
# Extra arguments go to `rlt run` (e.g. --duration 5).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/rlt" run paper-simulation --out "$ROOT/results/paper-simulation" "$@"
