"""Restart loading resumed at an accepted step, pure Python: the :class:`~rlt_common.resume.ResumePoint` of a
recorded test, and the restart core restored at it.

At the end of cycle i's reset the core's state is small and all of it is in the record:

* the targets d_1 .. d_i and the test times they became available (``rlt/target``);
* the load the judgment compares the next one with: the last load of cycle i whose last force is the accepted
  R_i (a window check that agreed keeps the windowed load, one that disagreed the longer one), its commands
  and forces (``rlt/setpoints``, ``rlt/measurements``), and where it sits on the history, from its length;
* the stream position: the end of cycle i's last load plus one reset;
* the restart window in force: every check that disagreed doubled it (``window_checks_failed`` per step), and
  the windowed cycles accepted since (every K-th is checked).

What is not restored is refused (:func:`refusal`): a compensator that learns from every load (``ilc``, an
identification) would need every load of the test, and a conventional RTHT cannot restart from rest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rlt_common.errors import ResumeError
from rlt_common.resume import ResumePoint
from rlt_common.safety import command_before_last
from rlt_restart_module.compensation import Compensation
from rlt_restart_module.core import RestartLoadingCore, StreamCore
from rlt_restart_module.stream_core import StreamConfig
from rlt_restart_module.window import LoadSpan


@dataclass(frozen=True)
class RecordedLoad:
    """One recorded load of a cycle.

    Attributes:
        attempt: Its attempt number.
        first_sample: The test's sample index of its first sample.
        command: Its commands (m), shape ``(m,)``.
        force: Its measured forces (N), shape ``(m,)``.
    """

    attempt: int
    first_sample: int
    command: np.ndarray
    force: np.ndarray


@dataclass(frozen=True)
class RecordedSteps:
    """The accepted steps 1 .. i of a record, each array shape ``(i,)`` (index k - 1 for step k).

    Attributes:
        targets: d_k (m).
        available_at: When d_k became available (s, test time).
        forces: R_k (N).
        force_time: Test time of R_k (s).
        attempts: Loads of step k.
        window: W of R_k's load (s; 0: from t = 0).
        checks_failed: Window checks of step k that disagreed.
        repeats: Loads of step k the judgment repeated.
        flagged: R_k was accepted flagged.
    """

    targets: np.ndarray
    available_at: np.ndarray
    forces: np.ndarray
    force_time: np.ndarray
    attempts: np.ndarray
    window: np.ndarray
    checks_failed: np.ndarray
    repeats: np.ndarray
    flagged: np.ndarray


def refusal(method: str, config: StreamConfig) -> str:
    """Why a test of ``method`` with ``config`` cannot be resumed ('' if it can): the parameter named."""
    if method != 'rlt':
        return (f'method {method}: a conventional RTHT cannot resume (its specimen would have to be in the state '
                'of the step it stopped at; restart loading reloads from rest)')
    if config.compensation.mode is Compensation.ILC:
        return ('restart_node.compensation=ilc: its corrections are learned from every load of the test, which '
                'a resume does not rebuild; resume with compensation inverse or none')
    if config.identify_every > 0 or config.identification_run > 0:
        key = 'identify_every' if config.identify_every > 0 else 'identification_run'
        return (f'restart_node.{key}: the identified model depends on every load of the test, which a resume '
                'does not rebuild; set it to 0 to resume')
    return ''


def resume_point(core: RestartLoadingCore, steps: RecordedSteps, loads: Sequence[RecordedLoad], total_steps: int,
                 segment: int, source: str) -> ResumePoint:
    """The point after the last step of ``steps``, from the record.

    Args:
        core: A fresh core of the run's configuration (its sample counts and window settings).
        steps: Steps 1 .. i as recorded.
        loads: Every recorded load of cycle i, in stream order.
        total_steps: N.
        segment: The segment the continuation writes.
        source: The bag, for messages.

    Raises:
        ResumeError: When the record of step i does not agree with itself (one line naming the step).
    """
    i = len(steps.targets)
    where = f'{source}: step {i}'
    if not loads:
        raise ResumeError(where, 'no load of this cycle is in the record')
    r_i = float(steps.forces[-1])
    kept = [ld for ld in loads if len(ld.force) and float(ld.force[-1]) == r_i]
    if not kept:
        raise ResumeError(where, f'no recorded load of this cycle ends at its force R_{i} = {r_i!r} N')
    previous, last = kept[-1], loads[-1]
    cfg = core.config
    previous_span(core, len(previous.command), i, where)  # a load no window of the configuration gives is refused
    w0 = round(cfg.window.window / cfg.dt) if cfg.window.enabled else 0
    failed = int(np.sum(steps.checks_failed))
    since = int(np.flatnonzero(steps.checks_failed)[-1]) if failed else 0
    counts = {'attempts': int(np.sum(steps.attempts)), 'repeats': int(np.sum(steps.repeats)),
              'flagged': int(np.sum(steps.flagged))}
    return ResumePoint(step=i, total_steps=total_steps, targets=steps.targets, available_at=steps.available_at,
                       forces=steps.forces, force_time=float(steps.force_time[-1]), attempt=last.attempt,
                       sample_offset=last.first_sample + len(last.command) + core.reset_samples,
                       cycle_used=len(last.command) + core.reset_samples, previous_force=previous.force,
                       previous_command=previous.command, last_command=float(last.command[-1]),
                       window_steps=w0 * 2 ** failed if w0 else 0,
                       windowed_accepted=int(np.count_nonzero(steps.window[since:] > 0)),
                       counts=counts, segment=segment, source=source)


def previous_span(core: RestartLoadingCore, length: int, step: int, where: str = '') -> tuple[LoadSpan, int]:
    """Where a load of ``length`` samples for d_step sat on the history, and its window (steps; 0: from t = 0).

    Raises:
        ResumeError: When no window of the configuration gives that length.
    """
    n = core.n
    if length == n * step + 1:
        return LoadSpan(0, 0, n * step), 0
    w, rest = divmod(length - core._runup_samples - 1, n)
    if core._runup_samples <= 0 or rest or not 1 <= w < step:
        raise ResumeError(where or f'step {step}', f'a load of {length} samples is neither a full restart '
                          f'({n * step + 1}) nor a window of this configuration')
    return LoadSpan(core._runup_samples, n * (step - w), n * step), w


def restore_file(core: StreamCore, method: str, path: str) -> None:
    """Restore ``core`` (of ``method``) at the point in ``path`` (the restart node's ``resume_file``).

    Raises:
        ResumeError: A file that cannot be read, or a test that cannot be resumed (one line naming it).
    """
    from pathlib import Path
    why = refusal(method, core.config)
    if why or not isinstance(core, RestartLoadingCore):
        raise ResumeError(path, why or f'method {method} cannot resume')
    restore(core, ResumePoint.read(Path(path)))


def restore(core: RestartLoadingCore, point: ResumePoint) -> None:
    """Put a fresh core at ``point``: cycle i accepted, its reset played, the next target awaited.

    Raises:
        ResumeError: If the core is not fresh, or the point does not fit its configuration.
    """
    if core.targets or core.sample_clock:
        raise ResumeError(point.source or 'resume', 'the core has started already: a resume restores a new one')
    for k in range(point.step):
        core.add_target(k + 1, float(point.targets[k]), float(point.available_at[k]), point.total_steps)
    i = point.step
    span, window = previous_span(core, len(point.previous_command), i)
    core._previous_force, core._previous_span = point.previous_force, span
    core._previous_window, core._previous_command = window, point.previous_command
    core._state, core._cycle, core._attempt = 'await_target', i, point.attempt
    core._wait_cycle, core._wait_attempt = i, point.attempt
    core._cycle_used = core._load_reset_len = point.cycle_used
    core.sample_offset = point.sample_offset
    if core.config.window.enabled:
        core._window_steps, core._windowed_accepted = point.window_steps, point.windowed_accepted
    reset = core._reset_from(core.history(i), point.last_command if core.compensator.active else None)
    core._last_command = float(reset[-1])
    core._prev_command = command_before_last(reset, len(reset), point.last_command)
    st = core.stats
    st.attempts, st.repeats, st.flagged = (point.counts.get('attempts', 0), point.counts.get('repeats', 0),
                                           point.counts.get('flagged', 0))
    if not math.isfinite(core._last_command):
        raise ResumeError(point.source or 'resume', f'the reset of step {i} does not end at a finite command')
