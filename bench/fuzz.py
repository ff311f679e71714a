"""Benchmark: the parsers' fuzzing (tests/unit/test_fuzz.py) with more examples than the test suite's 2000.

    source scripts/env.sh && python bench/fuzz.py [--examples 20000]

Runs every fuzz target with ``RLT_FUZZ_EXAMPLES`` examples and prints, per target, whether it passed (no
exception other than the project's own one-line errors; intact messages only from damaged bags) and its time.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--examples', type=int, default=20000)
    args = ap.parse_args()
    env = dict(os.environ, RLT_FUZZ_EXAMPLES=str(args.examples))
    r = subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider', str(REPO / 'tests/unit/test_fuzz.py'),
                        '-q', '-rA', '--durations=0'], cwd=REPO, env=env, capture_output=True, text=True)
    times = dict((m.group(2), float(m.group(1))) for m in re.finditer(r'([\d.]+)s call\s+\S+::(\w+)', r.stdout))
    status = dict((m.group(2), m.group(1)) for m in re.finditer(r'^(PASSED|FAILED) \S+::(\w+)', r.stdout, re.M))
    print(f'fuzzing with {args.examples} examples per target')
    print(f'{"target":55s} {"result":>7s} {"time s":>8s}')
    for name in sorted(status):
        print(f'{name:55s} {status[name]:>7s} {times.get(name, float("nan")):8.1f}')
    if r.returncode:
        print(r.stdout[-4000:], file=sys.stderr)
    return r.returncode


if __name__ == '__main__':
    raise SystemExit(main())
