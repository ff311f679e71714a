"""Multi-process runner: starts the three node executables as separate processes over DDS, monitors the
test from an in-process node (progress, outcome, per-step histories), and stops everything under control.

:class:`Supervisor` does it in named steps (:meth:`Supervisor.run`); the graph it starts is
:mod:`rlt_bringup.launch_plan`'s, the same as ``ros2 launch``'s, and so is its start gate
(:mod:`rlt_bringup.gate`). A recorder process (``rlt_recorder/recorder_node``) starts with the nodes and records
every topic to a rosbag2 bag. With ``hardware: udp`` and ``emulate_controller``, the controller emulator
(``rlt_actuator_sim/controller_emulator``) starts before the nodes, on a free loopback port. The actuator node
is a lifecycle node: it is configured and activated (armed) through its lifecycle services once the recorder
has subscribed to its topics, and nothing moves before. The numerical node is started with ``wait_for_start:
true`` and released through its start service only once the monitor's subscriptions have matched every
publisher and the recorder has subscribed to every topic the nodes publish, so no message of the test is missed
by either.

Stopping (see :mod:`rlt_common.stopping`): every process is started with the stop signals blocked until it has
installed its own handlers, and stops when ``rlt`` dies. On ``rlt``'s first stop signal, on the death of a
process, or when a node aborts, the monitor says ABORTED (the nodes return the specimen to rest), waits for
the nodes to end their controlled stops (a process that outlives :func:`stop_bound` gets its own SIGINT, then
SIGKILL), then tells the recorder the graph has ended (it closes the bag last); a third signal makes every
process exit at once (SIGUSR1).

The helpers other code imports from here live in :mod:`rlt_bringup.dds` (environment, executables),
:mod:`rlt_bringup.processes` (``ShmJanitor``) and :mod:`rlt_bringup.monitor` (progress, causes); they are
re-exported.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rlt_analysis.history import StepHistory
from rlt_bringup.case import RunConfig
from rlt_bringup.dashboard_run import DashboardSpec
from rlt_bringup.dds import dds_environment, executable, explicit_domain, free_udp_port
from rlt_bringup.launch_plan import RECORD_WINDOW, stop_bound
from rlt_bringup.monitor import cause_first, progress_line, root_cause
from rlt_bringup.processes import RECORDER_NICE, ShmJanitor
from rlt_bringup.supervisor import RunOptions, Supervisor
from rlt_common.stopping import StopSignals

__all__ = ['RECORD_WINDOW', 'RECORDER_NICE', 'RunOptions', 'ShmJanitor', 'Supervisor', 'dds_environment',
           'executable', 'explicit_domain', 'free_udp_port', 'progress_line', 'root_cause', 'run_graph',
           'stop_bound']
_cause_first = cause_first  # its former name, for the tests that import it


def run_graph(rc: RunConfig, out_dir: Path, *, show_progress: bool = True, timeout: float | None = None,
              log_level: str = 'warn', record: bool = True, storage: str = 'mcap',
              emulate_controller: bool = True, emulator_args: tuple[str, ...] = (), domain: int | None = None,
              session: int | None = None, signals: StopSignals | None = None,
              eta: Callable[[int, float], float] | None = None,
              resume: dict[str, Any] | None = None, remote: tuple[str, ...] = (),
              key_file: Path | None = None, dashboard: DashboardSpec | None = None) -> StepHistory:
    """Run one method of a case through the three-process graph (:class:`Supervisor`).

    Args:
        rc: Validated run configuration.
        out_dir: Results folder; parameters go to ``params/``, node logs to ``logs/``.
        show_progress: Print ``step i/N, cycles/s, ETA`` to stderr every 2 s.
        timeout: Wall-clock limit (s) for the whole run; ``None`` for none. Past it the test is stopped
            under control, as by a signal.
        log_level: ROS log level of the nodes.
        record: Record every topic to ``out_dir/bags/<method>`` (a rosbag2 bag; it must not exist).
        storage: ``mcap`` or ``sqlite3``.
        emulate_controller: With ``hardware: udp``, start the controller emulator on a free loopback port
            (``False``: the actuator node talks to the controller its parameters name).
        emulator_args: Extra arguments of the emulator (fault injection: ``--drop 0.05`` ...).
        domain: The ROS domain, held by the caller for the run (``None``: claim one here, see
            :mod:`rlt_bringup.isolation`).
        session: The run's session id (``None``: draw one).
        signals: The stop signals received by this process (``rlt`` installs them): the first stops the
            test under control, a third makes every process exit at once.
        eta: The progress line's ETA ``(step, elapsed s) -> s`` left, from the run's plan (``None``: extrapolated).
        resume: A resumed run's ``resume`` section (``rlt resume``: its segment, point file and origin).
        remote: Nodes started on other hosts (``rlt node``): waited for and checked, not started here.
        key_file: The run key (``None``: a new one in ``params/``).
        dashboard: Serve the run's live dashboard there (:mod:`rlt_bringup.dashboard_run`); ``None``: none.

    Returns:
        The per-step history, with ``info`` holding the outcome (``aborted``, ``reason``, ``interrupted``)
        and timings.
    """
    options = RunOptions(show_progress, timeout, log_level, record, storage, emulate_controller, emulator_args, eta,
                         resume, remote, key_file, dashboard)
    return Supervisor(rc, out_dir, options, domain, session, signals).run()

