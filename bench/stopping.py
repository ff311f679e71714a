"""Benchmark: how fast each way of stopping a run brings the specimen to rest, closes the bag and ends rlt.

    source scripts/env.sh && python bench/stopping.py [--repeats 3] [--clock accelerated,realtime]

For each stimulus (Ctrl-C to the process group, Ctrl-C twice, SIGTERM to rlt, the operator stop `rlt stop`,
SIGTERM to the actuator node, SIGKILL of rlt, SIGKILL of the restart node) a run of the paper case is started,
left to get under way, and stopped; the times are read from what the run left behind, from the moment the
stimulus was sent (wall clock):

* rest: when the actuator's ABORTED status (the specimen returned to the initial state, at rest) reached
  the recorder (its receive time in the bag);
* bag: when the bag's metadata.yaml was written (the recorder closed the bag last);
* exit: when rlt exited (after SIGKILL of rlt: when the last process of the run had gone).

Each figure is the median over the repeats, with the largest in brackets.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests' / 'e2e'))
from rlt_cli import procs as _procs  # noqa: E402 - the e2e tests' process finder

RLT = REPO / '.venv' / 'bin' / 'rlt'
ACCELERATED = ['--duration', '15']  # long enough for rlt stop to find it running
REALTIME = ['--clock', 'realtime', '--duration', '0.1', '--set', 'restart_node.cycle_period=1.4',
            '--set', 'restart_node.reset_duration=1.2', '--set', 'restart_node.stream_lead=1.0',
            '--set', 'restart_node.hold_lead=1.0', '--set', 'actuator_node.buffer_depth=1.2']
STIMULI = ('Ctrl-C (group SIGINT)', 'Ctrl-C twice', 'SIGTERM to rlt', 'rlt stop', 'SIGTERM to actuator_node',
           'SIGKILL of rlt', 'SIGKILL of restart_node')


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}


def _pid(exe: str, marker: str) -> int:
    for pid, cmd in _procs(marker).items():
        if exe in cmd:
            return pid
    raise SystemExit(f'{exe} is not running')


def _loading(bag: Path) -> bool:
    """The restart node has started loading (its RUNNING status is in what the bag holds so far)."""
    from rlt_analysis.bag import BagSource
    try:
        return any(m.source == 'restart_node' and m.state == 2
                   for _t, _ts, m in BagSource(bag).messages({'/rlt/status'}))
    except Exception:  # noqa: BLE001 - not yet a bag of the graph
        return False


def _one(clock: str, stimulus: str, out: Path) -> tuple[float, float, float]:
    from rlt_analysis.bag import BagSource
    cmd = [str(RLT), 'run', 'paper-simulation', '--method', 'rlt', '--quiet', '--out', str(out),
           *(ACCELERATED if clock == 'accelerated' else REALTIME)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                         env=_env())
    mcap = out / 'bags' / 'rlt' / 'rlt.mcap'
    deadline = time.monotonic() + 120
    while not (_loading(mcap.parent) if clock == 'realtime' else mcap.exists() and mcap.stat().st_size > 2_000_000):
        if p.poll() is not None or time.monotonic() > deadline:
            raise SystemExit(f'{clock} run did not get under way')
        time.sleep(0.3 if clock == 'realtime' else 0.01)
    if clock == 'realtime':
        time.sleep(1.0)  # mid-cycle
    t0 = time.time()
    marker = str(out)
    if stimulus.startswith('Ctrl-C'):
        os.killpg(p.pid, signal.SIGINT)
        if 'twice' in stimulus:
            time.sleep(0.3)
            os.killpg(p.pid, signal.SIGINT)
    elif stimulus == 'SIGTERM to rlt':
        p.send_signal(signal.SIGTERM)
    elif stimulus == 'rlt stop':
        subprocess.run([str(RLT), 'stop', '--out', str(out)], env=_env(), capture_output=True, check=True)
    elif stimulus == 'SIGTERM to actuator_node':
        os.kill(_pid('rlt_actuator_sim/actuator_node', marker), signal.SIGTERM)
    elif stimulus == 'SIGKILL of rlt':
        p.kill()
    elif stimulus == 'SIGKILL of restart_node':
        os.kill(_pid('rlt_restart_module/restart_node', marker), signal.SIGKILL)
    p.wait(timeout=180)
    while _procs(marker):
        time.sleep(0.01)
    t_exit = time.time() - t0
    meta = out / 'bags' / 'rlt' / 'metadata.yaml'
    t_bag = meta.stat().st_mtime - t0
    rest = [ts for _t, ts, m in BagSource(out / 'bags' / 'rlt').messages({'/rlt/status'})
            if m.source == 'actuator_node' and m.state in (3, 4)]
    t_rest = rest[-1] * 1e-9 - t0
    return t_rest, t_bag, t_exit


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeats', type=int, default=3)
    ap.add_argument('--clock', default='accelerated,realtime')
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix='rlt-bench-stop-') as tmp:
        for clock in args.clock.split(','):
            for stimulus in STIMULI:
                got = [_one(clock, stimulus, Path(tmp) / f'{clock}-{len(rows)}-{k}') for k in range(args.repeats)]
                cols = list(zip(*got))
                rows.append((clock, stimulus, *[(statistics.median(c), max(c)) for c in cols]))
                print(f'  {clock:11s} {stimulus:26s} done', file=sys.stderr, flush=True)
    print(f'stopping a run of paper-simulation (median [max] of {args.repeats}, s from the stimulus)')
    print(f'{"clock":11s} {"stimulus":26s} {"specimen at rest":>18s} {"bag closed":>16s} {"all exited":>16s}')
    for clock, stimulus, rest, bag, ex in rows:
        print(f'{clock:11s} {stimulus:26s} {rest[0]:9.2f} [{rest[1]:5.2f}] {bag[0]:7.2f} [{bag[1]:5.2f}] '
              f'{ex[0]:7.2f} [{ex[1]:5.2f}]')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
