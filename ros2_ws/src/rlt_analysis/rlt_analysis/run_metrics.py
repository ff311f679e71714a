"""The metrics of a run record and the comparisons between runs, with one table of their definitions
(:data:`DEFINITIONS`, in ``metrics.json`` and the report): the metric formulas are :mod:`rlt_analysis.metrics`."""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from rlt_analysis.compensation_metrics import DEFINITIONS as COMPENSATION_DEFINITIONS
from rlt_analysis.compensation_metrics import compensation_metrics
from rlt_analysis.history import StepHistory
from rlt_analysis.metrics import compare, tracking_error
from rlt_analysis.record import LOAD, RESET, WAIT, RunRecord
from rlt_analysis.reference import config_reference_key, reference_from_config, specimen_without_reference
from rlt_analysis.segments import interruptions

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
    'repeatability.repeats': 'loads the judgment repeated (a repeat: the error above the tolerance); the window '
                             "checks' loads and the reloads with a longer window are not repeats (window.*); "
                             'attempts_total counts every load',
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
    'window.*': 'the restart window of each step\'s force (rlt/restoring_force): steps from a window and from t = 0, '
                'the first and final W, its changes, the window checks made and failed and their largest error',
    'exposure.stroke_m': 'sum of |change| of the measured displacement over every sample streamed (m); '
                         'stroke_ratio: over one conventional pass, sum |d_i - d_(i-1)| of the accepted targets',
    'exposure.energy_j': 'sum of force x velocity x Ts over every sample: the energy the specimen dissipated (J); '
                         'energy_ratio: over one pass, sum R_i (d_i - d_(i-1))',
    'exposure.loadings': 'times the specimen was loaded from rest (restart loading: every attempt and check; the '
                         'conventional RTHT: 1); loadings_ratio: over one pass',
    'realtime.*.thread_cpu_pct': 'CPU time of the loop\'s thread / wall time since the loop started, percent of a core '
                                 '(process_cpu_s: the whole node process, start-up included)',
    **COMPENSATION_DEFINITIONS,
}
#: The entries of :data:`DEFINITIONS` that define :func:`comparisons`.
COMPARISON_TERMS = ('amplitude_deviation_pct', 'nrmse_pct', 'correlation_pct', 'signals')
#: /diagnostics status names of the two real-time loops.
STREAM_DIAG, PLAYBACK_DIAG = 'restart_node: setpoint stream', 'actuator_node: playback'
#: /diagnostics status name of the controller link (UDP bridge).
LINK_DIAG = 'actuator_node: controller link'


# -- metrics ----------------------------------------------------------------------------------------------
#: What a run's metrics keep of the bag's loss account (rlt_recorder.recording: the account).
RECORDING_KEYS = ('lossless', 'lost_messages', 'messages', 'stopped_by', 'nodes_announced', 'foreign_messages',
                  'dropped_by_nodes', 'refused_messages', 'refused_by_nodes', 'authenticated_nodes', 'write_error')


def longest_kept(rec: RunRecord) -> tuple[int, int] | None:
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
        longest = longest_kept(rec)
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
    rep = st.repeatability_error[1:done + 1]
    judged = rep[np.isfinite(rep)]
    att = st.attempts[1:done + 1]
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
        'recording': None if acc is None else {k: acc.get(k) for k in RECORDING_KEYS},
        'integrity': dict(rec.bag.integrity, summary=rec.bag.integrity_line()),
        # a resumed run: its bag segments, and each interruption (cause, test time, lab time lost)
        'segments': [{k: v for k, v in s.items() if k != 'interruption'} for s in rec.segments],
        'interruptions': interruptions(rec),
        'tracking': tracking,
        'repeatability': {
            'judged_cycles': int(len(judged)), 'max_error': float(np.max(judged)) if len(judged) else math.nan,
            'mean_error': float(np.mean(judged)) if len(judged) else math.nan,
            'tolerance': rp.get('repeat_tolerance', math.nan),
            'attempts_total': int(np.nansum(att)), 'max_attempts': int(np.nanmax(att)) if len(att) else 0,
            'repeats': _repeats(rec, att),
            'flagged_steps': int(np.nansum(st.flagged[1:done + 1]))},
        'timing': {
            'sample_period_s': Ts, 'samples': rec.total_samples, 'test_duration_s': test_duration,
            'excitation_duration_s': excitation, 'load_time_s': samples[LOAD] * Ts,
            'reset_time_s': samples[RESET] * Ts, 'wait_time_s': samples[WAIT] * Ts,
            'time_lost_waiting_s': samples[WAIT] * Ts,
            'time_factor': test_duration / excitation if excitation else math.nan,
            'cycles': len({c.cycle for c in loaded}), 'loadings': len(loaded),
            'mean_cycle_period_s': (test_duration / len(loaded)) if loaded else math.nan,
            'compute_time_mean_s': float(np.nanmean(st.compute_time[1:done + 1])) if done else math.nan,
            'compute_time_max_s': float(np.nanmax(st.compute_time[1:done + 1])) if done else math.nan},
        'peaks': {'displacement_m': float(np.nanmax(np.abs(st.target[:done + 1]))),
                  'force_n': float(np.nanmax(np.abs(st.force[:done + 1])))},
        'realtime': realtime_metrics(rec),
        'controller_link': link_metrics(rec),
        'window': window_metrics(rec),
        'exposure': exposure_metrics(rec),
        'compensation': compensation_metrics(rec.compensation, done) if rec.method == 'rlt' else None,
    }


def _repeats(rec: RunRecord, attempts: np.ndarray) -> int:
    """Loads the repeatability judgment repeated: as the restart node counted them; for older bags the
    attempts beyond one per step (which there also count the window checks' loads)."""
    if rec.repeats is not None:
        return int(sum(r for i, r in rec.repeats.items() if 1 <= i <= rec.completed_steps))
    return int(np.nansum(attempts) - np.count_nonzero(np.isfinite(attempts)))


def window_metrics(rec: RunRecord) -> dict[str, Any] | None:
    """The restart window over the run (``None`` when every force came from t = 0 and nothing was checked)."""
    w = [rec.windows[i] for i in sorted(rec.windows)]
    if not w or not any(x[0] > 0 or math.isfinite(x[1]) for x in w):
        return None
    windowed = [x[0] for x in w if x[0] > 0]
    return {'windowed_steps': len(windowed), 'full_restart_steps': len(w) - len(windowed),
            'first_window_s': windowed[0] if windowed else 0.0, 'final_window_s': w[-1][0],
            'window_changes': int(sum(1 for a, b in zip(windowed, windowed[1:]) if b != a)),
            'checks': int(sum(1 for x in w if math.isfinite(x[1]))),
            'checks_failed': int(sum(x[2] for x in w)),
            'max_check_error': max((x[1] for x in w if math.isfinite(x[1])), default=math.nan)}


def exposure_metrics(rec: RunRecord) -> dict[str, Any]:
    """What the specimen went through (from every sample measured), and as a ratio to one conventional pass
    through the accepted targets (stroke: sum |d_i - d_{i-1}|; energy: sum R_i (d_i - d_{i-1}); one loading)."""
    done = rec.completed_steps
    d = rec.steps.target[:done + 1]
    f = rec.steps.force[1:done + 1]
    dd = np.diff(d)
    one_stroke = float(np.nansum(np.abs(dd)))
    one_energy = float(np.nansum(f * dd))
    stroke, energy = rec.exposure.get('stroke_m', math.nan), rec.exposure.get('energy_j', math.nan)
    loadings = len([c for c in rec.cycles if c.samples.get(LOAD)]) if rec.method == 'rlt' else 1
    return {'stroke_m': stroke, 'energy_j': energy, 'loadings': loadings,
            'stroke_ratio': stroke / one_stroke if one_stroke else math.nan,
            'energy_ratio': energy / one_energy if one_energy else math.nan, 'loadings_ratio': float(loadings)}


def diag_number(text: str) -> float:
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
        d = {k: diag_number(last[k]) for k in keys + extra if k in last}
        d['reports'] = len(series)
        if d.get('elapsed_s'):
            d['thread_cpu_pct'] = 100.0 * d.get('thread_cpu_s', math.nan) / d['elapsed_s']
        if part == 'stream':
            lead = [diag_number(v['window_in_flight_min_samples']) for _, v in series
                    if 'window_in_flight_min_samples' in v]
            lead = [x for x in lead if math.isfinite(x)]
            d['in_flight_min_s'] = min(lead) * Ts if lead else math.nan
        else:
            d['buffer_level_min_s'] = diag_number(last.get('buffer_level_min_samples', 'nan')) * Ts
            d['longest_starvation_s'] = diag_number(last.get('longest_starvation_samples', 'nan')) * Ts
            d['buffer_capacity_s'] = d.pop('buffer_capacity_samples', math.nan) * Ts
        out[part] = d
    return out or None


def link_metrics(rec: RunRecord) -> dict[str, Any] | None:
    """The controller link's statistics (UDP bridge), from its last ``/diagnostics``: datagrams, refusals by
    reason (``refused_<reason>``), NACKs by reason, the feedback-timing check; ``None`` without a link."""
    series = rec.diagnostics.get(LINK_DIAG)
    if not series:
        return None
    out: dict[str, Any] = {k: diag_number(v) for k, v in series[-1][1].items()}
    out['reports'] = len(series)
    return out


def _compare(a: StepHistory, b: StepHistory) -> dict[str, Any] | None:
    """Displacement and force of ``a`` (test) against ``b`` over steps 1 .. n, the last step both reached."""
    n = min(a.completed_steps, b.completed_steps)
    if n < 2:
        return None
    return {'displacement': compare(a.target[1:n + 1], b.target[1:n + 1]),
            'force': compare(a.force[1:n + 1], b.force[1:n + 1]), 'steps_compared': n}


def comparisons(runs: Sequence[tuple[str, str, StepHistory]], references: Mapping[str, StepHistory],
                windowed: Collection[str]) -> dict[str, dict[str, Any]]:
    """The comparisons of a set of runs, the one rule for ``rlt run``, ``rlt offline`` and the report.

    Every restart-loading run against its reference, every pair of runs, and every conventional run against
    its reference, each named ``<a>_vs_<b>``: b is the baseline, whose RMS normalises the errors. In a pair,
    windowed restart loading comes first (the full restart, the paper's method, is its baseline), then full
    restarts, then conventional runs; by label within each.

    Args:
        runs: ``(label, method, history)`` of each run.
        references: The pure-numerical reference of each run, by label (a run without one is compared with
            the other runs only).
        windowed: Labels of the restart-loading runs with a restart window.

    Returns:
        ``{name: {'displacement': metrics, 'force': metrics, 'steps_compared': n}}`` (percent, see
        :data:`DEFINITIONS`); a pair with fewer than two steps in common is left out.
    """
    order = sorted(runs, key=lambda r: (r[1] != 'rlt', r[0] not in windowed, r[0]))
    pairs = [(la, ha, references[la], 'reference') for la, m, ha in order if m == 'rlt' and la in references]
    pairs += [(la, ha, hb, lb) for i, (la, _, ha) in enumerate(order) for lb, _, hb in order[i + 1:]]
    pairs += [(la, ha, references[la], 'reference') for la, m, ha in order if m != 'rlt' and la in references]
    out: dict[str, dict[str, Any]] = {}
    for la, ha, hb, lb in pairs:
        c = _compare(ha, hb)
        if c:
            out[f'{la}_vs_{lb}'] = c
    return out


def _labels(records: list[RunRecord]) -> list[str]:
    out: list[str] = []
    for r in records:
        base = r.label or r.bag.path.name
        label, k = base, 2
        while label in out:
            label, k = f'{base}-{k}', k + 1
        out.append(label)
    return out


def compute_metrics(records: list[RunRecord], references: Iterable[StepHistory] = ()
                    ) -> tuple[dict[str, Any], dict[str, StepHistory]]:
    """Every metric of the report, and the reference of each run (by run label).

    Args:
        records: The runs, one per bag.
        references: References computed already (``rlt run`` hands the case's): a run whose recorded
            configuration has one's key (:func:`~rlt_analysis.reference.config_reference_key`) uses it; for
            any other the reference is computed from the configuration, once per key. Where each run's came
            from is in ``metrics['report']['reference']`` (``given`` or computed).
    """
    labels = _labels(records)
    known = {ref.info['key']: ref for ref in references}
    given = set(known)
    refs: dict[str, StepHistory] = {}
    source: dict[str, str] = {}
    for label, r in zip(labels, records):
        other = specimen_without_reference(r.config.get('parameters', {}).get('actuator_node', {})) \
            if r.config else ''
        if other:
            source[label] = f'none: the {other} specimen has no pure-numerical reference'
        elif r.config:
            key = config_reference_key(r.config)
            source[label] = 'given' if key in given else 'computed from the recorded configuration'
            if key not in known:
                known[key] = reference_from_config(r.config)
            refs[label] = known[key]
    runs = {label: run_metrics(r) for label, r in zip(labels, records)}
    windowed = {label for label, r in zip(labels, records)
                if float((r.config or {}).get('parameters', {}).get('restart_node', {}).get('restart_window') or 0) > 0}
    comps = comparisons([(label, r.method, r.steps) for label, r in zip(labels, records)], refs, windowed)
    metrics = {'report': {'created_utc': _dt.datetime.now(_dt.UTC).isoformat(timespec='seconds'),
                          'bags': [str(r.bag.path) for r in records], 'runs': labels,
                          'reference': source},
               'runs': runs, 'comparisons': comps, 'definitions': DEFINITIONS}
    return metrics, refs
