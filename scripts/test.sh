#!/usr/bin/env bash
# Sets up whatever is missing (scripts/setup.sh), then runs the whole test suite: unit tests of the cores,
# in-process integration tests of the nodes, and multi-process end-to-end tests of the graph.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# Stale Fast DDS shared-memory locks from killed processes make new participants spin: clear ours.
find /dev/shm -maxdepth 1 -user "$(id -u)" \( -name 'fastrtps_*' -o -name 'sem.fastrtps_*' \) -mmin +1 -delete 2>/dev/null || true
exec "$ROOT/.venv/bin/python" -m pytest -p no:cacheprovider "$@"
