"""The report's compensation figures (matplotlib, Agg): the tracking error per step against each run's desired path,
the identified model per step with its uncertainty, and the loading system's frequency response (identified, the
compensator's initial model, and the simulated actuator's true one)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rlt_analysis.record import RunRecord


def _response(wn: float, zeta: float, delay: float, omega: np.ndarray) -> np.ndarray:
    """G(j omega) of ``wn^2 e^(-s tau) / (s^2 + 2 zeta wn s + wn^2)``, complex, the shape of ``omega``."""
    s = 1j * omega
    return wn * wn * np.exp(-s * delay) / (s * s + 2 * zeta * wn * s + wn * wn)


def _column(r: RunRecord, key: str) -> tuple[np.ndarray, np.ndarray]:
    steps = np.array(sorted(r.compensation), dtype=int)
    return steps, np.array([float(r.compensation[i][key]) for i in steps])


def compensation_figures(plt: Any, records: list[RunRecord], labels: list[str],
                         save: Callable[[Any, str, str], None]) -> None:
    """Add ``compensation.png`` and, where a model was identified, ``frequency_response.png``."""
    runs = [(lb, r) for lb, r in zip(labels, records) if r.method == 'rlt' and r.compensation]
    if not runs:
        return
    fitted = [(lb, r) for lb, r in runs if any(int(v['fit_step']) for v in r.compensation.values())]
    fig, axes = plt.subplots(1 + bool(fitted), 1, figsize=(9, 3.2 + 2.8 * bool(fitted)), squeeze=False)
    ax = axes[0, 0]
    for lb, r in runs:
        steps, e = _column(r, 'tracking_rms')
        _, d = _column(r, 'desired_rms')
        with np.errstate(divide='ignore', invalid='ignore'):
            pct = np.where(d > 0, 100.0 * e / d, np.nan)
        mode = str(r.compensation[int(steps[-1])]['compensation'])
        ax.semilogy(steps, pct, '.', ms=2, label=f'{lb} ({mode})')
    ax.set_xlabel('step (the cycle whose load gave R_i)')
    ax.set_ylabel('tracking error (%)')
    ax.set_title('rms(x - p) / rms(p - d_0) over each accepted load, p its desired path', fontsize=9)
    ax.legend(fontsize=7, markerscale=4)
    if fitted:
        ax2 = axes[1, 0]
        ax3 = ax2.twinx()
        for lb, r in fitted:
            steps, wn = _column(r, 'fit_natural_frequency')
            _, wn_sd = _column(r, 'fit_natural_frequency_std')
            _, z = _column(r, 'fit_damping_ratio')
            _, z_sd = _column(r, 'fit_damping_ratio_std')
            ok = np.isfinite(wn)
            line = ax2.plot(steps[ok], wn[ok], '-', lw=1, label=f'{lb} wn')[0]
            ax2.fill_between(steps[ok], (wn - 2 * wn_sd)[ok], (wn + 2 * wn_sd)[ok], color=line.get_color(), alpha=0.3)
            ax3.plot(steps[ok], z[ok], '--', lw=1, color=line.get_color(), label=f'{lb} zeta')
            ax3.fill_between(steps[ok], (z - 2 * z_sd)[ok], (z + 2 * z_sd)[ok], color=line.get_color(), alpha=0.15)
            true = _true_model(r)
            if true is not None:
                ax2.axhline(true[0], color='k', ls=':', lw=1)
                ax3.axhline(true[1], color='0.4', ls=':', lw=1)
        ax2.set_xlabel('step')
        ax2.set_ylabel('identified wn (rad/s)')
        ax3.set_ylabel('identified zeta (-)')
        ax2.set_title('latest identification at each step, +/- 2 standard deviations; dotted: the simulated '
                      "actuator's true values", fontsize=9)
        ax2.legend(fontsize=7, loc='upper left')
        ax3.legend(fontsize=7, loc='upper right')
    save(fig, 'compensation.png', 'Compensation: the tracking error of each accepted load against its desired path '
         '(without compensation the path is the command itself), and the loading system\'s model identified from '
         'the test\'s own loads, with its uncertainty.')
    if fitted:
        _frequency_figure(plt, fitted, save)


def _true_model(r: RunRecord) -> tuple[float, float] | None:
    """The simulated actuator's (wn, zeta) from the recorded configuration; ``None`` for other hardware."""
    act = (r.config or {}).get('parameters', {}).get('actuator_node', {})
    if str(act.get('hardware', 'simulated')) != 'simulated':
        return None
    try:
        return float(act['natural_frequency']), float(act['damping_ratio'])
    except (KeyError, TypeError, ValueError):
        return None


def _frequency_figure(plt: Any, fitted: list[tuple[str, RunRecord]], save: Callable[[Any, str, str], None]) -> None:
    f = np.logspace(-1, math.log10(200.0), 400)  # Hz
    omega = 2 * math.pi * f
    fig, (am, ap) = plt.subplots(2, 1, figsize=(9, 5.2), sharex=True)
    for lb, r in fitted:
        last = r.compensation[max(r.compensation)]
        g = _response(float(last['fit_natural_frequency']), float(last['fit_damping_ratio']),
                      float(last['fit_delay']), omega)
        line = am.semilogx(f, 20 * np.log10(np.abs(g)), lw=1.5, label=f'{lb}: identified at step '
                           f'{int(last["fit_step"])}')[0]
        ap.semilogx(f, np.degrees(np.unwrap(np.angle(g))), lw=1.5, color=line.get_color())
        rp = (r.config or {}).get('parameters', {}).get('restart_node', {})
        if 'compensator_natural_frequency' in rp:
            g0 = _response(float(rp['compensator_natural_frequency']), float(rp['compensator_damping_ratio']),
                           float(rp.get('compensator_delay', 0.0)), omega)
            am.semilogx(f, 20 * np.log10(np.abs(g0)), '--', lw=1, color=line.get_color(), label=f'{lb}: initial model')
            ap.semilogx(f, np.degrees(np.unwrap(np.angle(g0))), '--', lw=1, color=line.get_color())
        true = _true_model(r)
        if true is not None:
            gt = _response(true[0], true[1], 0.0, omega)
            am.semilogx(f, 20 * np.log10(np.abs(gt)), 'k:', lw=1.5, label=f'{lb}: simulated actuator (true)')
            ap.semilogx(f, np.degrees(np.unwrap(np.angle(gt))), 'k:', lw=1.5)
    am.set_ylabel('|G| (dB)')
    ap.set_ylabel('phase (deg)')
    ap.set_xlabel('frequency (Hz)')
    am.legend(fontsize=7)
    save(fig, 'frequency_response.png', 'The loading system\'s frequency response: the model identified from the '
         'test (the latest fit), the compensator\'s initial model, and for the simulated actuator its true one.')
