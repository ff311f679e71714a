"""``rlt resume DIR [--run RUN] [--allow-change NODE.PARAM ...] [--set NODE.PARAM=VALUE ...]``: go on with an
interrupted ``rlt run`` from its bag.

The bag is the checkpoint (:mod:`rlt_common.resume`). The command reads the run's segments
(``bags/<run>``, then ``bags/<run>.2``, ...), finds the last accepted step i, checks that the case, the ground
motion and the model are still the run's, writes the resume point (``params/<run>.<segment>.resume.npz``) and
runs the graph again as a new segment, ``bags/<run>.<segment>``: the numerical node re-integrates with the recorded
forces, the restart node restores its core at the end of cycle i's reset, the actuator is armed from rest with its
interlocks unchanged, and the test goes on at cycle i + 1. The results (histories, report, metrics) are of the
whole test, every segment read as one run, the interruptions marked.

Every check runs before anything is written into DIR: bad input is a one-line error (exit 2).
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlt_analysis.resume_read import SegmentRead, read_segments
from rlt_bringup.case import RunConfig, load_case, parse_settings
from rlt_common.errors import ConfigError, ResumeError
from rlt_common.resume import ResumePoint

#: Parameters the runner sets for each run (never compared, never carried over).
RUNNER_KEYS = frozenset({'session', 'recorded', 'wait_for_start', 'resume_file', 'record_window', 'controller_host',
                         'controller_port', 'controller_key_file', 'key_file'})
#: The parameters a resume may change (``--allow-change``): how the graph streams and watches, never what the
#: specimen or the model does. Any other difference from the run is refused.
CHANGEABLE = {
    'restart_node': frozenset({'stream_lead', 'hold_lead', 'stream_period', 'stream_window', 'loop_spin',
                               'diagnostics_period', 'peer_timeout', 'heartbeat_period', 'heartbeat_timeout'}),
    'numerical_node': frozenset({'heartbeat_period', 'heartbeat_timeout', 'step_timeout', 'peer_timeout'}),
    'actuator_node': frozenset({'heartbeat_period', 'heartbeat_timeout', 'loop_spin', 'diagnostics_period',
                                'bridge_timeout', 'bridge_retries', 'controller_heartbeat_period',
                                'controller_heartbeat_timeout', 'start_depth', 'buffer_depth'}),
}


@dataclass
class Prepared:
    """A checked resume, ready to run.

    Attributes:
        rc: The run's configuration (the bag's, with the allowed changes).
        point: Where it goes on.
        bags: The run's segments so far, in order.
        read: What was read from them.
        resume: The run configuration's ``resume`` section of the new segment.
        lost: What the record lost after the point, one line each.
    """

    rc: RunConfig
    point: ResumePoint
    bags: list[Path]
    read: SegmentRead
    resume: dict[str, Any]
    lost: list[str]


def segments(out: Path) -> dict[str, list[Path]]:
    """The runs of a results folder with their bag segments, in order (``bags/<run>``, ``bags/<run>.2`` ...)."""
    bags = out / 'bags'
    found: dict[str, dict[int, Path]] = {}
    for d in sorted(bags.iterdir()) if bags.is_dir() else []:
        if not d.is_dir():
            continue
        label, dot, num = d.name.rpartition('.')
        if dot and num.isdigit() and int(num) >= 2:
            found.setdefault(label, {})[int(num)] = d
        else:
            found.setdefault(d.name, {})[1] = d
    return {label: [s[k] for k in sorted(s)] for label, s in found.items() if 1 in s}


def _pick_run(out: Path, run: str | None) -> tuple[str, list[Path]]:
    if not out.is_dir():
        raise ResumeError(str(out), 'not a folder')
    runs = segments(out)
    if not runs:
        raise ResumeError(str(out), 'not a results folder of rlt run (no bags/<run>/ bag in it)')
    if run is not None:
        if run not in runs:
            raise ResumeError(str(out), f'no run {run!r} in it (runs: {", ".join(runs)})')
        return run, runs[run]
    if len(runs) == 1:
        return next(iter(runs.items()))
    raise ResumeError(str(out), f'{len(runs)} runs in it ({", ".join(runs)}): name one with --run')


def _recorded_settings(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The run's parameters as settings for its case (the runner's own left out)."""
    return {node: {k: v for k, v in values.items() if k not in RUNNER_KEYS}
            for node, values in (doc.get('parameters') or {}).items() if node in CHANGEABLE}


def _original_settings(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The settings the command that made the run gave its case (``--set``, ``--backend``, ``--bridge-mode``,
    ``--controller``), from its recorded command line."""
    import argparse
    ap = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    for opt in ('--set', '--backend', '--bridge-mode', '--controller'):
        ap.add_argument(opt, action='append' if opt == '--set' else 'store', default=[] if opt == '--set' else None)
    try:
        args, _rest = ap.parse_known_args(shlex.split(str(doc.get('command', '')))[1:])
        out = parse_settings(list(args.set))
    except (ValueError, ConfigError, argparse.ArgumentError, SystemExit):
        return {}
    act = out.setdefault('actuator_node', {})
    if getattr(args, 'backend', None):
        act['hardware'] = args.backend
    if getattr(args, 'bridge_mode', None):
        act['bridge_mode'] = args.bridge_mode
    if getattr(args, 'controller', None):
        act['hardware'] = 'udp'
    return out


def _differences(a: dict[str, dict[str, Any]], b: dict[str, dict[str, Any]]) -> list[tuple[str, Any, Any]]:
    """``(node.param, a's, b's)`` where two parameter sets differ (the runner's keys left out)."""
    out = []
    for node in CHANGEABLE:
        pa, pb = a.get(node, {}), b.get(node, {})
        for key in sorted(set(pa) | set(pb)):
            if key not in RUNNER_KEYS and pa.get(key) != pb.get(key):
                out.append((f'{node}.{key}', pa.get(key), pb.get(key)))
    return out


def _changeable(key: str) -> bool:
    node, _, param = key.partition('.')
    return param in CHANGEABLE.get(node, frozenset())


def prepare(out: Path, run: str | None, allow: list[str], sets: list[str]) -> Prepared:
    """Every check of a resume, nothing written (see the module's text).

    Raises:
        ResumeError, ConfigError, BagError: Bad input, in one line naming it.
    """
    label, bags = _pick_run(out, run)
    read = read_segments(bags)
    doc = read.config
    where = str(bags[-1])
    if doc is None:
        raise ResumeError(where, 'the bag holds no run configuration (rlt.run_config): it cannot be resumed')
    total = int(doc['ground_motion']['steps'])
    done = _accepted(read)
    if read.finished or done >= total:
        raise ResumeError(str(out), f'run {label} finished ({done}/{total} steps): there is nothing to resume')
    for key in allow:
        if not _changeable(key):
            raise ConfigError('--allow-change', key, 'is not a parameter a resume may change (only how the graph '
                              'streams and watches: ' + ', '.join(f'{n}.{p}' for n in CHANGEABLE
                                                                  for p in sorted(CHANGEABLE[n])[:2]) + ', ...)')
    extra = parse_settings(sets)
    for node, values in extra.items():
        for k in values:
            if f'{node}.{k}' not in allow:
                raise ConfigError('--set', f'{node}.{k}', 'changes the run\'s configuration: allow it with '
                                  f'--allow-change {node}.{k} (only how the graph streams and watches may change)')
    case_path = str((doc.get('case') or {}).get('path', ''))
    if not Path(case_path).is_file():
        raise ResumeError(where, f'the run\'s case file {case_path!r} is gone: a resume reads it again')
    case = load_case(case_path)
    clock = str(doc['clock'])
    last = read.last_config or doc
    recorded = {n: dict(v) for n, v in (last.get('parameters') or {}).items()}
    earlier = list((last.get('resume') or {}).get('changes_so_far', []))
    kept: dict[str, dict[str, Any]] = {}  # what earlier resumes were allowed to change stays as they left it
    for key in earlier:
        node, _, param = key.partition('.')
        kept.setdefault(node, {})[param] = recorded.get(node, {}).get(param)
    now = case.run_config(label, clock=clock, settings=_merge(_original_settings(doc), {
        'numerical_node': {'duration': recorded['numerical_node']['duration']}}, kept))
    for key, then, nowv in _differences(recorded, now.params):
        if key not in allow:
            raise ResumeError(case_path, f'{key} is {nowv!r} now, {then!r} in the run: the case changed since the '
                              + ('run (a resume goes on with the same test)' if not _changeable(key) else
                                 f'run; allow it with --allow-change {key}'))
    allowed_now: dict[str, dict[str, Any]] = {}
    for key in allow:
        node, _, param = key.partition('.')
        allowed_now.setdefault(node, {})[param] = now.params[node].get(param)
    rc = case.run_config(label, clock=clock, settings=_merge(_recorded_settings(last), allowed_now, extra))
    _same_inputs(last, rc, where)
    from rlt_restart_module.params import config_from_params
    from rlt_restart_module.resume import refusal
    why = refusal(rc.method, config_from_params(rc.restart_params))
    if why:
        raise ResumeError(where, why)
    point, lost = _point(read, rc, len(bags) + 1, where)
    resume = {'segment': len(bags) + 1, 'from_step': point.step, 'sample_offset': point.sample_offset,
              'test_time_s': point.force_time, 'previous_segments': [str(b) for b in bags],
              'point_file': str(out / 'params' / f'{label}.{len(bags) + 1}.resume.npz'),
              'interruption': _interruption(read, point, rc), 'allowed_changes': list(allow),
              'changes_so_far': sorted(set(earlier) | set(allow)), 'lost': lost}
    return Prepared(rc, point, bags, read, resume, lost)


def _merge(*layers: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for layer in layers:
        for node, values in layer.items():
            out.setdefault(node, {}).update(values)
    return out


def _same_inputs(doc: dict[str, Any], rc: RunConfig, where: str) -> None:
    """The ground motion and the model file are the run's (their SHA-256)."""
    gm = rc.ground_motion()
    then = (doc.get('ground_motion') or {}).get('sha256')
    if then and gm.sha256 != then:
        raise ResumeError(gm.source, f'the ground-motion file changed since the run (sha256 {then[:12]}... in the '
                          f'run, {gm.sha256[:12]}... now)')
    rec = [float(a) for a in gm.acceleration]
    if rec != (doc.get('ground_motion') or {}).get('acceleration_m_s2', rec):
        raise ResumeError(gm.source, 'the processed excitation differs from the run\'s')
    model = doc.get('numerical_model') or {}
    if model.get('model_file_sha256'):
        import hashlib
        p = Path(str(model.get('model_file_resolved', '')))
        sha = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ''
        if sha != model['model_file_sha256']:
            raise ResumeError(str(p), 'the model file changed since the run (or is gone): its SHA-256 differs')


def _accepted(read: SegmentRead) -> int:
    """The last step i with R_1 .. R_i and d_1 .. d_i all recorded."""
    i = 0
    while (row := read.steps.get(i + 1)) is not None and math.isfinite(row.force) and math.isfinite(row.target):
        i += 1
    return i


def _point(read: SegmentRead, rc: RunConfig, segment: int, where: str) -> tuple[ResumePoint, list[str]]:
    """The resume point at the last accepted step whose loads are whole in the record (some before it when the
    record was cut in them: the recorder may be up to ``record_window`` blocks behind the stream when a node is
    killed, and a killed node's samples in flight to it are lost), and what was lost after it."""
    import numpy as np

    from rlt_restart_module.core import RestartLoadingCore
    from rlt_restart_module.params import config_from_params
    from rlt_restart_module.resume import RecordedLoad, RecordedSteps, resume_point
    total = int(read.config['ground_motion']['steps']) if read.config else 0
    core = RestartLoadingCore(config_from_params(rc.restart_params), paced=False)
    last = _accepted(read)
    if last < 1:
        raise ResumeError(where, 'no step was accepted in the record: nothing to resume from (start it again '
                          'with rlt run)')
    why = ''
    for i in range(last, 0, -1):
        attempts = read.cycles.get(i, {})
        row = read.steps[i]
        loads = []
        for a in sorted(attempts):
            whole = attempts[a].whole()
            if whole is None:
                break
            loads.append(RecordedLoad(a, attempts[a].first_sample, *whole))
        if not loads or len(loads) != len(attempts) or loads[-1].attempt != row.attempts:
            why = why or f'the loads of step {i} are not whole in the record'
            continue
        rows = [read.steps[k] for k in range(1, i + 1)]

        def col(name: str, rows: list = rows) -> np.ndarray:
            return np.array([getattr(r, name) for r in rows], dtype=float)
        steps = RecordedSteps(col('target'), col('target_time'), col('force'), col('force_time'), col('attempts'),
                              col('window'), col('checks_failed'), col('repeats'), col('flagged'))
        point = resume_point(core, steps, loads, total, segment, where)
        lost = [f'step {k}: accepted, its loads not whole in the record: loaded again' for k in range(i + 1, last + 1)]
        if read.truncated:
            lost += read.truncated
        lost += read.damage
        return point, lost
    raise ResumeError(where, f'the last accepted step cannot be found: {why} (steps up to {last} have forces)')


def _interruption(read: SegmentRead, point: ResumePoint, rc: RunConfig) -> dict[str, Any]:
    """How the previous segment ended: the cause, the test time and the lab time lost (the samples played
    after the point, which the continuation plays again, and the actuator's own return to rest)."""
    ts = float(rc.restart['sample_period'])
    cause = '; '.join(f'{s}: {m}' for s, m in read.aborts[:2]) or (
        read.truncated[0] if read.truncated else 'the record ends without the end of the test')
    return {'cause': cause, 'test_time_s': read.last_sample * ts, 'resumed_at_test_time_s': point.sample_offset * ts,
            'lab_time_lost_s': (max(0, read.last_sample - point.sample_offset) + read.return_samples) * ts}


def describe(prep: Prepared) -> list[str]:
    """What ``rlt resume`` says before it arms: the rebuilt state and what was lost."""
    p, it = prep.point, prep.resume['interruption']
    lines = [f'{prep.rc.label}: resuming after step {p.step}/{p.total_steps} (test time {p.force_time:.3f} s, '
             f'{p.counts.get("attempts", 0)} loads so far, {p.counts.get("repeats", 0)} repeated) as segment '
             f'{prep.resume["segment"]} ({len(prep.bags)} before it)',
             f'{prep.rc.label}: the previous segment stopped at test time {it["test_time_s"]:.3f} s: {it["cause"]}; '
             f'lab time lost {it["lab_time_lost_s"]:.3f} s']
    lines += [f'{prep.rc.label}: lost: {line}' for line in prep.lost]
    return lines
