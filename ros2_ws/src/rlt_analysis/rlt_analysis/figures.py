"""The report's PNG figures (matplotlib, Agg) from run records: Figs. 5-6 of the paper (one restart period,
its tracking), the histories against the reference, and the real-time stream's timing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rlt_analysis.compensation_figures import compensation_figures
from rlt_analysis.history import StepHistory
from rlt_analysis.record import LOAD, RESET, WAIT, RunRecord
from rlt_analysis.run_metrics import PLAYBACK_DIAG, STREAM_DIAG, diag_number, longest_kept

_MAX_PLOT_POINTS = 200_000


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


def _mark_resumes(axes: tuple[Any, ...], records: list[RunRecord], scale: float) -> None:
    """A resumed run's interruptions as vertical lines at the step each segment went on after (``scale``: the
    axis's unit per step)."""
    for r in records:
        for seg in r.segments[1:]:
            for k, ax in enumerate(axes):
                ax.axvline(seg['from_step'] * scale, color='0.4', ls=':', lw=0.9,
                           label=f'{r.label} resumed after step {seg["from_step"]}' if k == 0 else None)


def make_figures(records: list[RunRecord], labels: list[str], refs: dict[str, StepHistory],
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
        tr = np.arange(len(ref.target)) * dt
        ax.plot(tr, ref.target * 1e3, 'k-', lw=1.4, label='reference (pure numerical)')
    styles = {'rtht': ('b-', 0.9), 'rlt': ('r--', 0.9)}
    for lb, r in zip(labels, records):
        n = r.completed_steps
        t = np.arange(n + 1) * r.dt
        sty, lw = styles.get(r.method, ('g-.', 0.9))
        ax.plot(t, r.steps.target[:n + 1] * 1e3, sty, lw=lw, label=lb.upper() if lb in styles else lb)
        if ref is not None:
            m = min(n, len(ref.target) - 1)
            axe.plot(t[:m + 1], (r.steps.target[:m + 1] - ref.target[:m + 1]) * 1e3, sty, lw=0.8, label=lb)
    _mark_resumes((ax, axe), records, dt)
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
        a1.plot(r.steps.measured_displacement[1:n + 1] * 1e3, r.steps.force[1:n + 1], sty, lw=0.6, label=lb)
        a2.plot(r.steps.measured_velocity[1:n + 1] * 1e3, r.steps.force[1:n + 1], sty, lw=0.6, label=lb)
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
        e = r.steps.repeatability_error[1:n + 1]
        if np.any(np.isfinite(e)):
            ax.semilogy(np.arange(1, n + 1), np.where(e > 0, e, np.nan), '.', ms=2, label=lb)
    _mark_resumes((ax,), records, 1.0)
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
    longest = longest_kept(rec)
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
        ct = r.steps.compute_time[1:n + 1]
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
    windowed = [(lb, r) for lb, r in zip(labels, records) if any(w[0] > 0 for w in r.windows.values())]
    if windowed:
        _window_figure(plt, windowed)
        save(plt.gcf(), 'restart_window.png',
             'Restart window W of each step\'s force (0: a full restart from t = 0, while the history is shorter '
             'than W and the run-up), the window checks made (circles) and those that disagreed and doubled W '
             '(crosses).')
    timed = [(lb, r) for lb, r in zip(labels, records) if r.diagnostics.get(PLAYBACK_DIAG)]
    if timed:
        _timing_figure(plt, timed, Ts)
        save(plt.gcf(), 'realtime_timing.png',
             'Real-time timing from /diagnostics: lateness histograms of the stream thread and of the 1 kHz '
             'playback clock (whole run); lateness p99 and maximum per report window; the look-ahead buffer level '
             '(lowest and highest per window, samples x Ts) with the cumulative underruns.')
    compensation_figures(plt, records, labels, save)
    return figs


def _window_figure(plt: Any, windowed: list[tuple[str, RunRecord]]) -> None:
    fig, ax = plt.subplots(figsize=(9, 3.2))
    for lb, r in windowed:
        steps = np.array(sorted(r.windows))
        w = np.array([r.windows[i][0] for i in steps])
        line = ax.step(steps, w, where='post', lw=1, label=lb)[0]
        checked = np.array([np.isfinite(r.windows[i][1]) for i in steps])
        failed = np.array([r.windows[i][2] > 0 for i in steps])
        ax.plot(steps[checked], w[checked], 'o', ms=4, mfc='none', color=line.get_color())
        ax.plot(steps[failed], w[failed], 'x', ms=7, color='r')
    ax.set_xlabel('step')
    ax.set_ylabel('restart window W (s)')
    ax.legend(fontsize=8)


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
            p99 = np.array([diag_number(v[1].get('window_lateness_p99_s', 'nan')) for v in series]) * 1e3
            mx = np.array([diag_number(v[1].get('window_lateness_max_s', 'nan')) for v in series]) * 1e3
            a2.semilogy(t, np.maximum(p99, 1e-4), ls, lw=0.9, label=f'{lb} {name.split(": ")[1]} p99')
            a2.semilogy(t, np.maximum(mx, 1e-4), ls, lw=0.6, alpha=0.7, label=f'{lb} {name.split(": ")[1]} max')
        play = r.diagnostics[PLAYBACK_DIAG]
        t = np.array([v[0] for v in play]) - play[0][0]
        lo = np.array([diag_number(v[1].get('window_buffer_level_min_samples', 'nan')) for v in play]) * Ts * 1e3
        hi = np.array([diag_number(v[1].get('window_buffer_level_max_samples', 'nan')) for v in play]) * Ts * 1e3
        a3.fill_between(t, lo, hi, step='post', alpha=0.3, label=f'{lb} buffer level (min-max)')
        a3.step(t, lo, where='post', lw=0.8)
        under = np.array([diag_number(v[1].get('underruns', 'nan')) for v in play])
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
