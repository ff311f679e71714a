#!/usr/bin/env bash
# Sets up whatever is missing (scripts/setup.sh), then runs the whole test suite: unit tests of the cores,
# in-process integration tests of the nodes, and multi-process end-to-end tests of the graph.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
# The multi-host tests drop packets at random with nftables (this kernel may have no netem): from Debian, as root.
if ! command -v nft >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "test: installing nftables with apt-get" >&2
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nftables >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nftables >/dev/null; }; } \
    || echo "test: nftables could not be installed: the multi-host tests will skip" >&2
fi
# The dashboard's real-browser tests drive Debian's headless Chromium through its chromedriver (Selenium, PyPI).
if ! { command -v chromium && command -v chromedriver; } >/dev/null 2>&1 && [ "$(id -u)" = 0 ] \
    && command -v apt-get >/dev/null 2>&1; then
  echo "test: installing chromium and chromium-driver with apt-get" >&2
  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 \
         && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; }; } \
    || echo "test: chromium could not be installed: the dashboard's browser tests will skip" >&2
fi
source "$ROOT/scripts/env.sh"
cd "$ROOT"
# Stale Fast DDS shared-memory files left by killed processes make new participants spin: remove ours of which
# no file (segment, its _el lock, its sem.*_mutex) is mapped or held open by a live process. (Deleting the files
# of a live graph breaks its shared-memory transport: an earlier version of this line did, and aborted a
# real-time run going on beside the tests; a port's mutex is mapped only while locked, so its segment counts.)
in_use="$( (cat /proc/[0-9]*/maps 2>/dev/null; ls -l /proc/[0-9]*/fd/ 2>/dev/null) | grep -o '/dev/shm/[^ ]*' \
  | sed -e 's|^/dev/shm/||' -e 's|^sem\.||' -e 's|_mutex$||' -e 's|_el$||' | sort -u || true)"
for f in /dev/shm/fastrtps_* /dev/shm/sem.fastrtps_*; do
  [ -O "$f" ] || continue
  base="${f#/dev/shm/}"; base="${base#sem.}"; base="${base%_mutex}"; base="${base%_el}"
  grep -qxF "$base" <<<"$in_use" && continue
  find "$f" -maxdepth 0 -mmin +1 -delete 2>/dev/null || true
done
# Two workers (pytest-xdist), each test file whole on one (module fixtures, such as the kill matrix's runs, run
# once): the end-to-end tests wait on their graphs much of the time. RLT_TEST_WORKERS=1 runs them one by one;
# an explicit -n in the arguments wins.
workers="${RLT_TEST_WORKERS:-2}"
par=()
if [ "$workers" != 1 ] && [ "$workers" != 0 ] && ! printf '%s\n' "$@" | grep -qE '^(-n|--numprocesses)'; then
  par=(-n "$workers" --dist loadfile)
fi
exec "$ROOT/.venv/bin/python" -m pytest -p no:cacheprovider "${par[@]}" "$@"
