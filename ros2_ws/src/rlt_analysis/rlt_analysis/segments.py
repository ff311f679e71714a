"""The bag segments of one resumed run read as one test (pure Python, no rclpy).

A run that ``rlt resume`` continued has a bag per segment: ``bags/<run>`` and ``bags/<run>.2`` ...; each later one's
run configuration has a ``resume`` section (the step it went on after, the test's sample index its stream starts
at, the previous segments, how the one before it ended). :func:`merge_segments` folds the records of one run into
one: the per-step histories of each segment after the step it went on from, the cycle statistics and kept samples
on the test's sample count, the statuses of the last segment, and :attr:`RunRecord.segments` listing every segment
with the interruption before it (the cause, the test time, the lab time lost).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from rlt_analysis.history import StepHistory
from rlt_analysis.record import CycleSamples, RunRecord, _ending


def _resume(rec: RunRecord) -> dict[str, Any] | None:
    r = (rec.config or {}).get('resume')
    return r if isinstance(r, dict) and r.get('segment') else None


def merge_segments(records: list[RunRecord]) -> list[RunRecord]:
    """The records with every resumed segment folded into the record of its run before it (in the given order;
    a segment whose run is not among the records stays on its own)."""
    out: list[RunRecord] = []
    for rec in records:
        r = _resume(rec)
        base = next((o for o in reversed(out) if o.label == rec.label), None) if r else None
        if base is None or r is None:
            if not rec.segments:
                rec.segments = [{'segment': 1 if r is None else int(r['segment']), 'bag': str(rec.bag.path),
                                 'from_step': 0 if r is None else int(r['from_step'])}]
            out.append(rec)
            continue
        out[out.index(base)] = _fold(base, rec, r)
    return out


def _fold(a: RunRecord, b: RunRecord, r: dict[str, Any]) -> RunRecord:
    """``b``, a segment that went on after step ``r['from_step']``, folded into ``a``."""
    i, offset = int(r['from_step']), int(r['sample_offset'])
    steps = StepHistory.blank(a.steps.label, max(a.total_steps, b.total_steps), a.steps.dt)
    steps.grow(max(len(a.steps.target), len(b.steps.target)))
    for name in StepHistory.ARRAYS:
        x, y, z = getattr(a.steps, name), getattr(b.steps, name), getattr(steps, name)
        z[:min(len(x), i + 1)] = x[:i + 1]
        z[i + 1:len(y)] = y[i + 1:]
    steps.info = dict(b.steps.info)
    state = {}
    for k, x in a.state.items():
        y = b.state.get(k, np.full(len(x), np.nan))
        z = np.full(max(len(x), len(y)), np.nan)
        z[:min(len(x), i + 1)] = x[:i + 1]
        z[i + 1:len(y)] = y[i + 1:]
        state[k] = z
    cycles = [c for c in a.cycles if c.cycle <= i and c.first_sample < offset]
    cycles += [dataclasses.replace(c, first_sample=c.first_sample + offset) for c in b.cycles]
    kept = {k: v for k, v in a.kept.items() if k[0] <= i}
    for key, v in b.kept.items():
        kept[key] = CycleSamples(v.sample_index + offset, v.phase, v.command, v.displacement, v.velocity, v.force)
    diagnostics = {name: list(d) for name, d in a.diagnostics.items()}
    for name, d in b.diagnostics.items():
        diagnostics.setdefault(name, []).extend(d)
    repeats = None if a.repeats is None or b.repeats is None else {
        **{k: v for k, v in a.repeats.items() if k <= i}, **b.repeats}
    it = dict(r.get('interruption') or {})
    segs = list(a.segments) + [{'segment': int(r['segment']), 'bag': str(b.bag.path), 'from_step': i,
                                'sample_offset': offset, 'interruption': it, 'lost': list(r.get('lost') or [])}]
    merged = RunRecord(
        bag=b.bag, config=a.config, method=a.method or b.method, clock=a.clock or b.clock,
        total_steps=max(a.total_steps, b.total_steps), steps=steps, state=state, cycles=cycles, kept=kept,
        statuses=dict(b.statuses), aborts=list(b.aborts), sample_period=a.sample_period,
        total_samples=offset + b.total_samples, ended='', stop='', diagnostics=diagnostics,
        windows={**{k: v for k, v in a.windows.items() if k <= i}, **b.windows},
        exposure={k: a.exposure.get(k, 0.0) + b.exposure.get(k, 0.0) for k in set(a.exposure) | set(b.exposure)},
        repeats=repeats, compensation={**{k: v for k, v in a.compensation.items() if k <= i}, **b.compensation},
        segments=segs)
    merged.ended, merged.stop = _ending(merged)
    return merged


def interruptions(rec: RunRecord) -> list[dict[str, Any]]:
    """Each interruption of a run, for the report: the segment after it, the step it went on after, the cause,
    the test time it stopped at and the lab time lost (s)."""
    out = []
    for s in rec.segments[1:]:
        it = s.get('interruption') or {}
        out.append({'segment': s['segment'], 'resumed_after_step': s['from_step'], 'cause': it.get('cause', ''),
                    'stopped_at_test_time_s': it.get('test_time_s'),
                    'resumed_at_test_time_s': it.get('resumed_at_test_time_s'),
                    'lab_time_lost_s': it.get('lab_time_lost_s'), 'lost': s.get('lost', [])})
    return out
