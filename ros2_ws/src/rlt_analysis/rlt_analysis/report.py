"""``report``: metrics, figures and a self-contained HTML report from bags alone.

    rlt report BAG [BAG ...] [--out DIR] [--step I]
    ros2 run rlt_analysis report BAG [BAG ...] [--out DIR] [--step I]

Each bag is rebuilt into a :class:`~rlt_analysis.record.RunRecord`; the pure-numerical reference is
recomputed from the configuration recorded in the bag (frame, damper, the processed excitation), so
neither the case file nor the ground-motion file is needed. Output in DIR (default ``report/``):
``metrics.json``, PNG figures, ``cycles_<run>.csv`` (one row per loading: timing, tracking, judgment), and
``report.html`` embedding the figures with a table of the metrics.
"""

from __future__ import annotations

import argparse
import base64
import datetime as _dt
import html
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.jsonfile import clean, write_json
from rlt_analysis.metrics import compare, tracking_error
from rlt_analysis.record import LOAD, RESET, WAIT, RunRecord, read_run
from rlt_common.errors import BagError, RltError

DEFINITIONS = {
    'amplitude_deviation_pct': '100 |max|x| - max|y|| / max|y| (x test, y reference), per-step signals',
    'nrmse_pct': '100 rms(x - y) / rms(y): RMS error normalised by the reference RMS (not its peak)',
    'correlation_pct': '100 x Pearson correlation coefficient of x and y',
    'signals': 'displacement: targets d_1..d_n; force: damper forces R_1..R_n returned to the numerical model; '
               'n = last step both runs completed',
    'tracking.nrmse_pct': '100 rms(measured - command) / rms(command) over every load-phase sample of every cycle',
    'tracking.peak_error_pct': '100 max|measured - command| / max|command| over the same samples',
    'tracking.delay_s': 'lag maximising the correlation of measured and commanded displacement (normalised over '
                        'the overlap at each lag, searched within 0.25 s) over the load phase of the longest '
                        'cycle (RLT) or the whole load stream (RTHT); positive = the actuator lags',
    'repeatability.error': 'normalised RMS force difference between a cycle and the previous one over the common '
                           'history (the judgment); max and mean over the judged cycles',
    'timing.test_duration_s': 'samples streamed x sample period: the test time from the first to the last sample',
    'timing.time_lost_waiting_s': 'samples in wait phases x sample period (the specimen held at its initial state)',
    'timing.compute_time_mean_s': "mean of the numerical node's measured computation time per step (compute_time "
                                  'of the targets; the emulated delay not included); _max_s: the longest step',
    'timing.time_factor': 'test duration / duration of the excitation (1 = a conventional real-time test)',
    'realtime.*.lateness_*_s': 'wake-up time minus deadline of a periodic loop (restart_node: the stream thread, '
                               'every stream_period; actuator_node: the 1 kHz playback clock), whole run; '
                               'percentiles read from a histogram with 50 bins per decade (at most 4.7 % above '
                               'the exact value), maximum exact',
    'realtime.*.deadline_misses': 'ticks that started more than one period late',
    'realtime.playback.underruns': 'playback ticks with no setpoint in the look-ahead buffer (the last command was '
                                   'held; the stream resumed where it paused)',
    'realtime.playback.buffer_level_min_s': 'fewest samples left in the look-ahead buffer after a tick (until the '
                                            'end-of-test block arrived), x Ts',
    'realtime.stream.in_flight_min_s': 'fewest samples in flight (sent, not yet measured) after a stream pass, until '
                                       'the end block, x Ts',
    'realtime.stream.latency_*_s': 'time from publishing a setpoint block to receiving its measurements (the '
                                   'look-ahead in flight plus transport)',
    'realtime.*.thread_cpu_pct': 'CPU time of the loop\'s thread / wall time since the loop started, percent of a core '
                                 '(process_cpu_s: the whole node process, start-up included)',
}
#: /diagnostics status names of the two real-time loops.
STREAM_DIAG, PLAYBACK_DIAG = 'restart_node: setpoint stream', 'actuator_node: playback'
_MAX_PLOT_POINTS = 200_000


# -- reference --------------------------------------------------------------------------------------------
def reference_from_config(cfg: dict[str, Any]) -> dict[str, np.ndarray]:
    """The pure-numerical reference d_0..d_N (m), R_0..R_N (N) from a recorded run configuration."""
    from rlt_actuator_sim.specimen import ViscousDamper
    from rlt_analysis.reference import reference_histories
    try:
        n, a = cfg['parameters']['numerical_node'], cfg['parameters']['actuator_node']
        ag = np.asarray(cfg['ground_motion']['acceleration_m_s2'], dtype=float)
        d, r = reference_histories(n, ag, ViscousDamper(a['damper_coefficient'], a['damper_exponent']),
                                   cfg.get('reference_velocity', 'implicit'))
    except (KeyError, TypeError) as exc:
        raise BagError('rlt.run_config', f'incomplete run configuration (missing {exc})') from exc
    return {'target': d, 'force': r}


def _ref_key(cfg: dict[str, Any]) -> tuple:
    n, a, g = cfg['parameters']['numerical_node'], cfg['parameters']['actuator_node'], cfg['ground_motion']
    model = tuple(sorted((k, v) for k, v in n.items() if isinstance(v, (int, float, str, bool))
                         and k not in ('clock', 'compute_delay', 'wait_for_start', 'exit_on_finish')))
    return (model, a['damper_coefficient'], a['damper_exponent'],
            g['sha256'], g['steps'], g.get('scale'), cfg.get('reference_velocity'))


# -- metrics ----------------------------------------------------------------------------------------------
def _longest_kept(rec: RunRecord) -> tuple[int, int] | None:
    """The kept (cycle, attempt) with the most load samples (RLT: the whole history), or ``None``."""
    return max(rec.kept, key=lambda k: int(np.sum(rec.kept[k].phase == LOAD)), default=None)


def _delay_span(rec: RunRecord) -> tuple[np.ndarray, np.ndarray, str] | None:
    """Commanded and measured load samples the delay is estimated on, and what they are.

    RLT: the load phase of the longest kept cycle (the whole history). RTHT: the load samples of the whole
    test in order (its cycles are one step each, too short on their own).
    """
    if not rec.kept:
        return None
    if rec.method == 'rtht':
        keys = sorted(rec.kept)
        what = f'the load samples of cycles {keys[0][0]}-{keys[-1][0]}'
    else:
        longest = _longest_kept(rec)
        if longest is None:
            return None
        keys = [longest]
        what = f'the load phase of cycle {keys[0][0]} (attempt {keys[0][1]})'
    cmd, meas = [], []
    for k in keys:
        cs = rec.kept[k]
        sel = (cs.phase == LOAD) & np.isfinite(cs.displacement)
        cmd.append(cs.command[sel])
        meas.append(cs.displacement[sel])
    c, m = np.concatenate(cmd), np.concatenate(meas)
    return (c, m, what) if len(c) >= 4 else None


def _model_summary(cfg: dict[str, Any]) -> dict[str, Any]:
    """The numerical model of the run as recorded: model, integrator, file, the file's units, and what the
    backend changed of the state its ``build`` left (the initial state, the model time)."""
    m = cfg.get('numerical_model', {})
    return {'model': m.get('model', ''), 'integrator': m.get('integrator', ''), 'model_file': m.get('model_file', ''),
            'model_units': m.get('model_units', 'N-m-s'), 'notes': list(m.get('notes', [])),
            'warnings': list(m.get('warnings', []))}


def run_metrics(rec: RunRecord) -> dict[str, Any]:
    """Metrics of one run that need no other run: tracking, repeatability, timing, peaks, ending."""
    st = rec.steps
    done = rec.completed_steps
    Ts = rec.sample_period
    load = [c for c in rec.cycles if c.load_samples]
    loaded = [c for c in rec.cycles if c.samples.get(LOAD)]
    err_sq = sum(c.err_sq for c in load)
    cmd_sq = sum(c.cmd_sq for c in load)
    err_pk = max((c.err_peak for c in load), default=math.nan)
    cmd_pk = max((c.cmd_peak for c in load), default=math.nan)
    tracking: dict[str, Any] = {
        'nrmse_pct': math.nan if not cmd_sq else 100.0 * math.sqrt(err_sq / cmd_sq),
        'peak_error_pct': math.nan if not cmd_pk else 100.0 * err_pk / cmd_pk,
        'load_samples': sum(c.load_samples for c in load), 'delay_s': math.nan, 'delay_over': ''}
    span = _delay_span(rec)
    if span is not None:
        cmd, meas, what = span
        tracking['delay_s'] = tracking_error(cmd, meas, Ts)['delay_s']
        tracking['delay_over'] = what
    rep = st['repeatability_error'][1:done + 1]
    judged = rep[np.isfinite(rep)]
    att = st['attempts'][1:done + 1]
    rp = (rec.config or {}).get('parameters', {}).get('restart_node', {})
    samples = {ph: sum(c.samples.get(ph, 0) for c in rec.cycles) for ph in (LOAD, RESET, WAIT)}
    excitation = done * rec.dt
    test_duration = rec.total_samples * Ts
    acc = rec.bag.recording_account()
    return {
        'bag': str(rec.bag.path), 'storage': rec.bag.storage, 'method': rec.method, 'clock': rec.clock,
        'case': (rec.config or {}).get('case', {}).get('name', ''),
        'ended': rec.ended, 'stop': rec.stop, 'completed_steps': done, 'total_steps': rec.total_steps,
        'numerical_model': _model_summary(rec.config or {}),
        'recording': None if acc is None else {k: acc.get(k) for k in ('lossless', 'lost_messages', 'messages',
                                                                       'stopped_by', 'nodes_announced',
                                                                       'foreign_messages', 'dropped_by_nodes',
                                                                       'write_error')},
        'integrity': dict(rec.bag.integrity, summary=rec.bag.integrity_line()),
        'tracking': tracking,
        'repeatability': {
            'judged_cycles': int(len(judged)), 'max_error': float(np.max(judged)) if len(judged) else math.nan,
            'mean_error': float(np.mean(judged)) if len(judged) else math.nan,
            'tolerance': rp.get('repeat_tolerance', math.nan),
            'attempts_total': int(np.nansum(att)), 'max_attempts': int(np.nanmax(att)) if len(att) else 0,
            'repeats': int(np.nansum(att) - np.count_nonzero(np.isfinite(att))),
            'flagged_steps': int(np.nansum(st['flagged'][1:done + 1]))},
        'timing': {
            'sample_period_s': Ts, 'samples': rec.total_samples, 'test_duration_s': test_duration,
            'excitation_duration_s': excitation, 'load_time_s': samples[LOAD] * Ts,
            'reset_time_s': samples[RESET] * Ts, 'wait_time_s': samples[WAIT] * Ts,
            'time_lost_waiting_s': samples[WAIT] * Ts,
            'time_factor': test_duration / excitation if excitation else math.nan,
            'cycles': len({c.cycle for c in loaded}), 'loadings': len(loaded),
            'mean_cycle_period_s': (test_duration / len(loaded)) if loaded else math.nan,
            'compute_time_mean_s': float(np.nanmean(st['compute_time'][1:done + 1])) if done else math.nan,
            'compute_time_max_s': float(np.nanmax(st['compute_time'][1:done + 1])) if done else math.nan},
        'peaks': {'displacement_m': float(np.nanmax(np.abs(st['target'][:done + 1]))),
                  'force_n': float(np.nanmax(np.abs(st['force'][:done + 1])))},
        'realtime': realtime_metrics(rec),
    }


def _num(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def realtime_metrics(rec: RunRecord) -> dict[str, Any] | None:
    """The stream and playback timing of a real-time run, from its last ``/diagnostics`` of each loop
    (cumulative over the run); ``None`` for a run without them."""
    out: dict[str, Any] = {}
    Ts = rec.sample_period
    keys = ('ticks', 'deadline_misses', 'lateness_p50_s', 'lateness_p99_s', 'lateness_p999_s', 'lateness_max_s',
            'period_mean_s', 'period_max_s', 'elapsed_s', 'thread_cpu_s', 'process_cpu_s')
    for name, part, extra in ((STREAM_DIAG, 'stream', ('latency_p50_s', 'latency_p99_s', 'latency_max_s',
                                                       'samples_sent', 'stream_lead_samples', 'hold_lead_samples')),
                              (PLAYBACK_DIAG, 'playback', ('underruns', 'underrun_events', 'samples_played',
                                                           'buffer_capacity_samples'))):
        series = rec.diagnostics.get(name)
        if not series:
            continue
        last = series[-1][1]
        d = {k: _num(last[k]) for k in keys + extra if k in last}
        d['reports'] = len(series)
        if d.get('elapsed_s'):
            d['thread_cpu_pct'] = 100.0 * d.get('thread_cpu_s', math.nan) / d['elapsed_s']
        if part == 'stream':
            lead = [_num(v['window_in_flight_min_samples']) for _, v in series if 'window_in_flight_min_samples' in v]
            lead = [x for x in lead if math.isfinite(x)]
            d['in_flight_min_s'] = min(lead) * Ts if lead else math.nan
        else:
            d['buffer_level_min_s'] = _num(last.get('buffer_level_min_samples', 'nan')) * Ts
            d['longest_starvation_s'] = _num(last.get('longest_starvation_samples', 'nan')) * Ts
            d['buffer_capacity_s'] = d.pop('buffer_capacity_samples', math.nan) * Ts
        out[part] = d
    return out or None


def _compare(a: dict[str, np.ndarray], na: int, b: dict[str, np.ndarray], nb: int) -> dict[str, Any] | None:
    n = min(na, nb)
    if n < 2:
        return None
    return {'displacement': compare(a['target'][1:n + 1], b['target'][1:n + 1]),
            'force': compare(a['force'][1:n + 1], b['force'][1:n + 1]), 'steps_compared': n}


def _labels(records: list[RunRecord]) -> list[str]:
    out: list[str] = []
    for r in records:
        base = r.label or r.bag.path.name
        label, k = base, 2
        while label in out:
            label, k = f'{base}-{k}', k + 1
        out.append(label)
    return out


def compute_metrics(records: list[RunRecord]) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    """Every metric of the report, and the references used (by run label)."""
    labels = _labels(records)
    refs: dict[str, dict[str, np.ndarray]] = {}
    cache: dict[tuple, dict[str, np.ndarray]] = {}
    for label, r in zip(labels, records):
        if r.config:
            key = _ref_key(r.config)
            if key not in cache:
                cache[key] = reference_from_config(r.config)
            refs[label] = cache[key]
    runs = {label: run_metrics(r) for label, r in zip(labels, records)}
    comps: dict[str, Any] = {}
    for label, r in zip(labels, records):
        if label in refs:
            ref = refs[label]
            c = _compare(r.steps, r.completed_steps, ref, len(ref['target']) - 1)
            if c:
                comps[f'{label}_vs_reference'] = c
    order = sorted(range(len(records)), key=lambda k: (records[k].method != 'rlt', labels[k]))
    for i, ia in enumerate(order):
        for ib in order[i + 1:]:
            a, b = records[ia], records[ib]
            c = _compare(a.steps, a.completed_steps, b.steps, b.completed_steps)
            if c:
                comps[f'{labels[ia]}_vs_{labels[ib]}'] = c
    metrics = {'report': {'created_utc': _dt.datetime.now(_dt.UTC).isoformat(timespec='seconds'),
                          'bags': [str(r.bag.path) for r in records], 'runs': labels},
               'runs': runs, 'comparisons': comps, 'definitions': DEFINITIONS}
    return metrics, refs


# -- figures ----------------------------------------------------------------------------------------------
def _decimate(x: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    step = max(1, len(x) // _MAX_PLOT_POINTS)
    return (x[::step],) + tuple(y[::step] for y in ys)


def _shade_phases(ax: Any, t: np.ndarray, phase: np.ndarray) -> None:
    colors = {LOAD: ('#dbe9f6', 'load'), RESET: ('#fde2c8', 'reset'), WAIT: ('#e6e6e6', 'wait')}
    edges = np.flatnonzero(np.diff(phase)) + 1
    starts = np.r_[0, edges]
    ends = np.r_[edges, len(phase)]
    seen = set()
    for s, e in zip(starts, ends):
        ph = int(phase[s])
        color, name = colors[ph]
        ax.axvspan(t[s], t[min(e, len(t) - 1)], color=color, lw=0, label=None if ph in seen else name, zorder=0)
        seen.add(ph)


def make_figures(records: list[RunRecord], labels: list[str], refs: dict[str, dict[str, np.ndarray]],
                 out: Path, step: int) -> list[tuple[str, str]]:
    """Write the PNG figures; returns ``[(file name, caption)]``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figs: list[tuple[str, str]] = []

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        figs.append((name, caption))

    main = next((k for k, r in enumerate(records) if r.method == 'rlt'), 0)
    rec = records[main]
    Ts = rec.sample_period
    # Fig. 5: one restart period of the chosen step (its last attempt), stages labelled.
    keys = sorted(k for k in rec.kept if k[0] == step)
    if keys:
        cs = rec.kept[keys[-1]]
        t = (cs.sample_index - cs.sample_index[0]) * Ts
        fig, ax = plt.subplots(figsize=(9, 3.6))
        _shade_phases(ax, t, cs.phase)
        tt, c, d = _decimate(t, cs.command, cs.displacement)
        ax.plot(tt, c * 1e3, 'k-', lw=1.0, label='command')
        ok = np.isfinite(d)
        ax.plot(tt[ok], d[ok] * 1e3, 'r--', lw=0.8, label='measured')
        ax.set_xlabel('time within the cycle (s)')
        ax.set_ylabel('displacement (mm)')
        ax.set_title(f'{labels[main]}: restart period of step {step} (attempt {keys[-1][1]})')
        ax.legend(loc='upper right', fontsize=8)
        save(fig, 'fig5_restart_period.png', f'One restart period (step {step}): the whole history is re-loaded '
             'from the initial state (load), returned quadratically (reset) and held (wait).')
    # Fig. 6: a stretch of the command stream around the chosen step.
    around = sorted(k for k in rec.kept if abs(k[0] - step) <= 1)
    if around:
        parts = [rec.kept[k] for k in around]
        si = np.concatenate([p.sample_index for p in parts])
        c = np.concatenate([p.command for p in parts])
        ph = np.concatenate([p.phase for p in parts])
        o = np.argsort(si, kind='stable')
        si, c, ph = si[o], c[o], ph[o]
        t = si * Ts
        fig, ax = plt.subplots(figsize=(9, 3.4))
        _shade_phases(ax, t, ph)
        tt, cc = _decimate(t, c)
        ax.plot(tt, cc * 1e3, 'k-', lw=0.8, label='command')
        ax.set_xlabel('test time (s)')
        ax.set_ylabel('command (mm)')
        ax.set_title(f'{labels[main]}: command stream, cycles {around[0][0]}-{around[-1][0]}')
        ax.legend(loc='upper right', fontsize=8)
        save(fig, 'fig6_command_stream.png', 'A stretch of the 1-kHz command stream: consecutive restart cycles.')
    # Fig. 7: displacement response, reference vs runs, with the error.
    fig, (ax, axe) = plt.subplots(2, 1, figsize=(9, 5.2), sharex=True, gridspec_kw={'height_ratios': [3, 1.3]})
    ref = refs.get(labels[main])
    dt = rec.dt
    if ref is not None:
        tr = np.arange(len(ref['target'])) * dt
        ax.plot(tr, ref['target'] * 1e3, 'k-', lw=1.4, label='reference (pure numerical)')
    styles = {'rtht': ('b-', 0.9), 'rlt': ('r--', 0.9)}
    for lb, r in zip(labels, records):
        n = r.completed_steps
        t = np.arange(n + 1) * r.dt
        sty, lw = styles.get(r.method, ('g-.', 0.9))
        ax.plot(t, r.steps['target'][:n + 1] * 1e3, sty, lw=lw, label=lb.upper() if lb in styles else lb)
        if ref is not None:
            m = min(n, len(ref['target']) - 1)
            axe.plot(t[:m + 1], (r.steps['target'][:m + 1] - ref['target'][:m + 1]) * 1e3, sty, lw=0.8, label=lb)
    ax.set_ylabel('displacement (mm)')
    ax.legend(fontsize=8)
    ax.set_title('Displacement response of the frame')
    axe.set_xlabel('time (s)')
    axe.set_ylabel('error vs ref. (mm)')
    save(fig, 'fig7_displacement.png', 'Displacement response: reference vs RTHT vs RTHT-RLT; below, each '
         "run's difference from the reference.")
    # Fig. 11: damper hysteresis.
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8))
    for lb, r in zip(labels, records):
        n = r.completed_steps
        sty, lw = styles.get(r.method, ('g-.', 0.9))
        a1.plot(r.steps['displacement'][1:n + 1] * 1e3, r.steps['force'][1:n + 1], sty, lw=0.6, label=lb)
        a2.plot(r.steps['velocity'][1:n + 1] * 1e3, r.steps['force'][1:n + 1], sty, lw=0.6, label=lb)
    a1.set_xlabel('displacement (mm)')
    a1.set_ylabel('damper force (N)')
    a2.set_xlabel('velocity (mm/s)')
    a2.set_ylabel('damper force (N)')
    a1.legend(fontsize=8)
    a1.set_title('force-displacement')
    a2.set_title('force-velocity')
    save(fig, 'fig11_hysteresis.png', 'Damper hysteresis from the forces returned to the numerical model '
         '(measured displacement and velocity at each target).')
    # Repeatability error per cycle, with attempts.
    fig, ax = plt.subplots(figsize=(9, 3.2))
    for lb, r in zip(labels, records):
        n = r.completed_steps
        e = r.steps['repeatability_error'][1:n + 1]
        if np.any(np.isfinite(e)):
            ax.semilogy(np.arange(1, n + 1), np.where(e > 0, e, np.nan), '.', ms=2, label=lb)
    tol = (rec.config or {}).get('parameters', {}).get('restart_node', {}).get('repeat_tolerance')
    if tol:
        ax.axhline(tol, color='k', ls=':', lw=1, label=f'tolerance {tol:g}')
    ax.set_xlabel('cycle (step)')
    ax.set_ylabel('repeatability error (-)')
    ax.legend(fontsize=8)
    save(fig, 'repeatability.png', 'Repeatability error of each cycle against the previous one (the judgment); '
         'cycles above the tolerance are repeated.')
    # Tracking error per cycle.
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for lb, r in zip(labels, records):
        if r.method == 'rtht':
            continue  # its cycles are single steps: a per-cycle ratio to the command is meaningless
        cyc = [c for c in r.cycles if c.load_samples]
        a1.plot([c.cycle for c in cyc], [c.tracking_peak_pct for c in cyc], '.', ms=2, label=f'{lb} peak')
        a1.plot([c.cycle for c in cyc], [c.tracking_nrmse_pct for c in cyc], '.', ms=2, label=f'{lb} NRMS')
    a1.set_xlabel('cycle')
    a1.set_ylabel('tracking error (%)')
    if a1.get_legend_handles_labels()[0]:  # an RTHT-only report has no per-cycle points
        a1.legend(fontsize=7)
    longest = _longest_kept(rec)
    if longest is not None:
        cs = rec.kept[longest]
        sel = cs.phase == LOAD
        t = (cs.sample_index[sel] - cs.sample_index[0]) * Ts
        tt, c, d = _decimate(t, cs.command[sel], cs.displacement[sel])
        a2.plot(tt, (d - c) * 1e3, 'r-', lw=0.5)
        a2.set_title(f'cycle {longest[0]}: measured - command', fontsize=9)
    a2.set_xlabel('time within the cycle (s)')
    a2.set_ylabel('tracking error (mm)')
    a1.set_ylim(0, min(100.0, a1.get_ylim()[1]))
    save(fig, 'tracking.png', 'Actuator tracking error: per restart cycle (normalised RMS and peak over its load '
         'phase, percent of the command; short early cycles exceed the 100 % shown), and along the longest cycle.')
    # Computation time of the numerical substructure per step (from the targets' compute_time).
    fig, ax = plt.subplots(figsize=(9, 3.2))
    dt_num = None
    for lb, r in zip(labels, records):
        n = r.completed_steps
        ct = r.steps['compute_time'][1:n + 1]
        if np.any(np.isfinite(ct) & (ct > 0)):
            ax.semilogy(np.arange(1, n + 1), np.where(ct > 0, ct * 1e3, np.nan), '.', ms=2, label=lb)
        dt_num = (r.config or {}).get('parameters', {}).get('numerical_node', {}).get('dt', dt_num)
    if dt_num:
        ax.axhline(dt_num * 1e3, color='k', ls=':', lw=1, label=f'dt = {dt_num * 1e3:g} ms')
    ax.set_xlabel('step')
    ax.set_ylabel('compute time (ms)')
    ax.legend(fontsize=8)
    save(fig, 'compute_time.png', 'Computation time of each step of the numerical substructure (measured in the '
         'numerical node, without the emulated delay); a conventional real-time test needs it below dt.')
    timed = [(lb, r) for lb, r in zip(labels, records) if r.diagnostics.get(PLAYBACK_DIAG)]
    if timed:
        _timing_figure(plt, timed, Ts)
        save(plt.gcf(), 'realtime_timing.png',
             'Real-time timing from /diagnostics: lateness histograms of the stream thread and of the 1 kHz '
             'playback clock (whole run); lateness p99 and maximum per report window; the look-ahead buffer level '
             '(lowest and highest per window, samples x Ts) with the cumulative underruns.')
    return figs


def _timing_figure(plt: Any, timed: list[tuple[str, RunRecord]], Ts: float) -> None:
    from rlt_common.looptiming import BINS_PER_DECADE, N_BINS, bin_upper_edge, decode_histogram
    fig, axes = plt.subplots(3, 1, figsize=(9, 9.5))
    a1, a2, a3 = axes
    edges = np.array([bin_upper_edge(i) for i in range(-1, N_BINS)])  # lower edge of bin 0 shown at 10^-1/50 us
    for lb, r in timed:
        for name, ls in ((STREAM_DIAG, '-'), (PLAYBACK_DIAG, '--')):
            series = r.diagnostics.get(name)
            if not series or 'lateness_histogram' not in series[-1][1]:
                continue
            counts = decode_histogram(series[-1][1]['lateness_histogram'])
            nz = np.flatnonzero(counts)
            if not len(nz):
                continue
            lo, hi = nz[0], nz[-1] + 1
            a1.stairs(counts[lo:hi], edges[lo:hi + 1] * 1e3, ls=ls, label=f'{lb}: {name.split(": ")[1]}')
            t = np.array([v[0] for v in series]) - series[0][0]
            p99 = np.array([_num(v[1].get('window_lateness_p99_s', 'nan')) for v in series]) * 1e3
            mx = np.array([_num(v[1].get('window_lateness_max_s', 'nan')) for v in series]) * 1e3
            a2.semilogy(t, np.maximum(p99, 1e-4), ls, lw=0.9, label=f'{lb} {name.split(": ")[1]} p99')
            a2.semilogy(t, np.maximum(mx, 1e-4), ls, lw=0.6, alpha=0.7, label=f'{lb} {name.split(": ")[1]} max')
        play = r.diagnostics[PLAYBACK_DIAG]
        t = np.array([v[0] for v in play]) - play[0][0]
        lo = np.array([_num(v[1].get('window_buffer_level_min_samples', 'nan')) for v in play]) * Ts * 1e3
        hi = np.array([_num(v[1].get('window_buffer_level_max_samples', 'nan')) for v in play]) * Ts * 1e3
        a3.fill_between(t, lo, hi, step='post', alpha=0.3, label=f'{lb} buffer level (min-max)')
        a3.step(t, lo, where='post', lw=0.8)
        under = np.array([_num(v[1].get('underruns', 'nan')) for v in play])
        if np.nanmax(under) > 0:
            ax_u = a3.twinx()
            ax_u.step(t, under, 'r-', where='post', lw=0.8, label=f'{lb} underruns')
            ax_u.set_ylabel('underruns (cumulative)', color='r')
    a1.set_xscale('log')
    a1.set_yscale('log')
    a1.set_xlabel(f'lateness (ms), {BINS_PER_DECADE} bins per decade')
    a1.set_ylabel('ticks')
    a1.legend(fontsize=7)
    a2.set_xlabel('wall time since the first report (s)')
    a2.set_ylabel('lateness per window (ms)')
    a2.legend(fontsize=6, ncol=2)
    a3.set_xlabel('wall time since the first report (s)')
    a3.set_ylabel('look-ahead buffer (ms)')
    a3.legend(fontsize=7, loc='lower right')
    fig.suptitle('real-time stream timing')


# -- per-cycle table ----------------------------------------------------------------------------------
CYCLE_COLUMNS = ('cycle', 'attempt', 'first_sample', 'start_s', 'load_s', 'reset_s', 'wait_s',
                 'tracking_nrmse_pct', 'tracking_peak_pct', 'repeatability_error', 'attempts', 'force_n')


def write_cycles_csv(path: Path, rec: RunRecord) -> None:
    """One row per loading (cycle attempt) in stream order: timing, tracking, and the step's judgment.

    ``repeatability_error``, ``attempts`` and ``force_n`` are those of the step the cycle loads (the accepted
    attempt's), empty where the cycle is not a step (the initial wait, cycle 0).
    """
    import csv
    Ts = rec.sample_period
    st = rec.steps
    with path.open('w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(CYCLE_COLUMNS)
        for c in rec.cycles:
            i = c.cycle
            step = 0 < i < len(st['force'])
            w.writerow([i, c.attempt, c.first_sample, f'{c.first_sample * Ts:.6f}', f'{c.samples[LOAD] * Ts:.6f}',
                        f'{c.samples[RESET] * Ts:.6f}', f'{c.samples[WAIT] * Ts:.6f}',
                        '' if math.isnan(c.tracking_nrmse_pct) else repr(c.tracking_nrmse_pct),
                        '' if math.isnan(c.tracking_peak_pct) else repr(c.tracking_peak_pct),
                        (repr(float(st['repeatability_error'][i]))
                         if step and np.isfinite(st['repeatability_error'][i]) else ''),
                        int(st['attempts'][i]) if step and np.isfinite(st['attempts'][i]) else '',
                        repr(float(st['force'][i])) if step and np.isfinite(st['force'][i]) else ''])


# -- HTML -------------------------------------------------------------------------------------------------
def _fmt(v: Any) -> str:
    if v is None:
        return '—'
    if isinstance(v, float):
        return f'{v:.6g}'
    return html.escape(str(v))


def _rows(prefix: str, obj: Any) -> list[tuple[str, Any]]:
    if isinstance(obj, dict):
        out = []
        for k, v in obj.items():
            out += _rows(f'{prefix}.{k}' if prefix else str(k), v)
        return out
    return [(prefix, obj)]


def write_html(path: Path, metrics: dict[str, Any], figs: list[tuple[str, str]], out: Path) -> None:
    """One self-contained page: figures embedded as data URIs, every metric in tables with its definition.

    Each metric cell carries ``data-key`` (its dotted path in ``metrics.json``) and ``data-value`` (the exact
    JSON value), so the page can be checked against the JSON file.
    """
    m = clean(metrics)
    parts = ['<!DOCTYPE html><html><head><meta charset="utf-8"><title>RTHT-RLT report</title><style>'
             'body{font-family:sans-serif;max-width:1000px;margin:2em auto;color:#222}'
             'table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;'
             'padding:2px 8px;text-align:left}td.v{text-align:right;font-family:monospace}'
             'img{max-width:100%}.stop{background:#fff3cd;padding:6px}</style></head><body>',
             '<h1>RTHT-RLT test report</h1>',
             f'<p>Generated {html.escape(m["report"]["created_utc"])} from: '
             + ', '.join(f'<code>{html.escape(b)}</code>' for b in m['report']['bags']) + '</p>']
    for label, run in m['runs'].items():
        parts.append(f'<p class="stop"><b>{html.escape(label)}</b>: {html.escape(run["stop"])}</p>')
        nm = run.get('numerical_model') or {}
        if nm.get('model'):
            parts.append(f'<p><b>{html.escape(label)}</b> numerical model: {html.escape(nm["model"])} '
                         + (f'<code>{html.escape(Path(nm["model_file"]).name)}</code> ' if nm.get('model_file') else '')
                         + f'(model units {html.escape(nm["model_units"])}; integrator {html.escape(nm["integrator"])})'
                         + ''.join(f'<br>{html.escape(n)}' for n in nm.get('notes', [])) + '</p>')
    parts.append('<h2>Comparisons</h2><table><tr><th>comparison</th><th>signal</th>'
                 '<th>amplitude deviation %</th><th>NRMSE %</th><th>correlation %</th><th>steps</th></tr>')
    for name, c in m['comparisons'].items():
        for sig in ('displacement', 'force'):
            cells = ''.join(f'<td class="v" data-key="comparisons.{name}.{sig}.{k}" data-value="{c[sig][k]!r}">'
                            f'{_fmt(c[sig][k])}</td>'
                            for k in ('amplitude_deviation_pct', 'nrmse_pct', 'correlation_pct'))
            parts.append(f'<tr><td>{html.escape(name)}</td><td>{sig}</td>{cells}'
                         f'<td class="v" data-key="comparisons.{name}.steps_compared" '
                         f'data-value="{c["steps_compared"]!r}">{c["steps_compared"]}</td></tr>')
    parts.append('</table>')
    for label, run in m['runs'].items():
        parts.append(f'<h2>Run {html.escape(label)}</h2><table><tr><th>metric</th><th>value</th></tr>')
        for key, v in _rows('', run):
            parts.append(f'<tr><td>{html.escape(key)}</td><td class="v" data-key="runs.{html.escape(label)}.'
                         f'{html.escape(key)}" data-value="{html.escape(repr(v))}">{_fmt(v)}</td></tr>')
        parts.append('</table>')
    parts.append('<h2>Figures</h2>')
    for name, caption in figs:
        data = base64.b64encode((out / name).read_bytes()).decode()
        parts.append(f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
                     f'<figcaption>{html.escape(caption)}</figcaption></figure>')
    parts.append('<h2>Definitions</h2><table>')
    for k, v in m['definitions'].items():
        parts.append(f'<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>')
    parts.append('</table></body></html>')
    path.write_text('\n'.join(parts))


# -- entry point ------------------------------------------------------------------------------------------
def make_report(bags: list[Path], out: Path, step: int | None = None) -> dict[str, Any]:
    """Read ``bags`` and write ``metrics.json``, the figures and ``report.html`` to ``out``.

    Args:
        bags: Bag directories (one per run, e.g. RLT and RTHT of one case).
        out: Output folder (created).
        step: Step whose restart period Figs. 5-6 show; default the step of the peak target displacement.

    Returns:
        The metrics.
    """
    t0 = time.perf_counter()
    chosen: list[int] = []

    def around(steps: dict[str, np.ndarray]) -> set[int]:
        if step is not None:
            chosen.append(step)
        else:
            n = np.flatnonzero(~np.isnan(steps['force']))
            d = np.abs(steps['target'][:int(n[-1]) + 1]) if len(n) else np.zeros(1)
            chosen.append(max(1, int(np.nanargmax(d))))
        return {chosen[0] - 1, chosen[0], chosen[0] + 1}

    records = [read_run(bags[0], keep=around)]
    step = chosen[0]
    records += [read_run(b, keep={step - 1, step, step + 1}) for b in bags[1:]]
    metrics, refs = compute_metrics(records)
    metrics['report']['step_shown'] = step
    out.mkdir(parents=True, exist_ok=True)
    figs = make_figures(records, metrics['report']['runs'], refs, out, step)
    for label, rec in zip(metrics['report']['runs'], records):
        write_cycles_csv(out / f'cycles_{label}.csv', rec)
    metrics['report']['figures'] = [f for f, _ in figs]
    metrics['report']['analysis_wall_time_s'] = time.perf_counter() - t0
    write_json(out / 'metrics.json', metrics)
    write_html(out / 'report.html', metrics, figs, out)
    return metrics


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='report', description='Metrics, figures and an HTML report from RTHT-RLT bags.')
    ap.add_argument('bags', nargs='+', type=Path, help='bag directories (e.g. results/CASE/bags/rlt ../rtht)')
    ap.add_argument('--out', type=Path, default=Path('report'), help='output folder (default ./report)')
    ap.add_argument('--step', type=int, default=None, help='step shown in Figs. 5-6 (default: peak displacement)')
    return ap


def main(argv: list[str] | None = None, prog: str = 'report') -> int:
    """Entry point of ``ros2 run rlt_analysis report`` (and of ``rlt report``)."""
    args = _parser().parse_args(argv)
    try:
        metrics = make_report(args.bags, args.out, args.step)
    except RltError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return 2
    damaged = False
    for label, run in metrics['runs'].items():
        print(f'{prog}: {label}: {run["stop"]}', file=sys.stderr)
        if run['integrity']['damaged_chunks'] or run['integrity']['truncated']:
            damaged = True
            print(f'{prog}: {label}: record: {run["integrity"]["summary"]}', file=sys.stderr)
    print(f'{prog}: {args.out / "report.html"} ({metrics["report"]["analysis_wall_time_s"]:.1f} s)', file=sys.stderr)
    return 1 if damaged else 0


if __name__ == '__main__':
    raise SystemExit(main())
