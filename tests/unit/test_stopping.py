"""Stop signals without ROS: counted, never fatal while a child starts, and a supervisor's death is a stop."""

import os
import signal
import subprocess
import sys
import time

import pytest

from rlt_common.stopping import ORPHANED, StopSignals, stop_signals_blocked

CHILD = '''
import os, signal, sys, time
time.sleep(float(sys.argv[1]))  # "importing": the stop signals are still blocked here
from rlt_common.stopping import StopSignals, watch_supervisor
s = StopSignals(prog='child', quiet=True).install()
watch_supervisor()
print('up', flush=True)
deadline = time.monotonic() + 20
while not s.requested and time.monotonic() < deadline:
    time.sleep(0.01)
print('stopped by', s.first, s.count, flush=True)
'''


@pytest.fixture
def restore_handlers():
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1)}
    yield
    for s, h in saved.items():
        signal.signal(s, h)


def _wait(pred, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline
        time.sleep(0.005)


def test_signals_are_counted_and_the_third_means_exit_now(restore_handlers):
    s = StopSignals(prog='t', quiet=True).install()
    os.kill(os.getpid(), signal.SIGTERM)
    _wait(lambda: s.count == 1)
    assert s.requested and s.first == 'SIGTERM' and not s.exit_now
    os.kill(os.getpid(), signal.SIGINT)
    _wait(lambda: s.count == 2)
    assert not s.exit_now  # a second signal changes nothing
    os.kill(os.getpid(), signal.SIGHUP)
    _wait(lambda: s.count == 3)
    assert s.exit_now and s.names == ['SIGTERM', 'SIGINT', 'SIGHUP']
    t = StopSignals(prog='t', quiet=True).install()
    os.kill(os.getpid(), signal.SIGUSR1)  # what rlt sends on its own third signal
    _wait(lambda: t.exit_now)
    assert t.exit_now and t.count == 0


def test_interrupt_after_raises_only_from_the_nth_signal(restore_handlers):
    s = StopSignals(prog='t', quiet=True, interrupt_after=3).install()
    os.kill(os.getpid(), signal.SIGINT)
    os.kill(os.getpid(), signal.SIGINT)
    _wait(lambda: s.count == 2)
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        _wait(lambda: False, 5.0)


def test_a_signal_during_a_childs_start_up_is_held_then_handled_as_a_stop():
    """Sent while the child is still 'importing' (handlers not installed), the SIGTERM would kill it; started
    with the stop signals blocked, the child receives it once its handlers are in: a controlled stop."""
    env = dict(os.environ)
    env.pop('RLT_SUPERVISOR_PID', None)
    with stop_signals_blocked():
        p = subprocess.Popen([sys.executable, '-c', CHILD, '1.0'], stdout=subprocess.PIPE, text=True, env=env)
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0 and out.splitlines() == ['up', 'stopped by SIGINT 2'], out


def test_the_supervisors_death_stops_its_child():
    """A child started by a supervisor gets SIGTERM when the supervisor dies (even by SIGKILL)."""
    sup = ('import os, subprocess, sys, time\n'
           'env = dict(os.environ, RLT_SUPERVISOR_PID=str(os.getpid()))\n'
           f'p = subprocess.Popen([sys.executable, "-c", {CHILD!r}, "0"], env=env)\n'
           'print(p.pid, flush=True)\n'
           'time.sleep(60)\n')
    s = subprocess.Popen([sys.executable, '-c', sup], stdout=subprocess.PIPE, text=True)
    child = int(s.stdout.readline())
    time.sleep(1.5)  # the child is up
    s.kill()
    s.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        os.kill(child, signal.SIGKILL)
        raise AssertionError('the child outlived its supervisor')
    # the child's own, controlled stop, counted once however often the kernel repeats the signal
    assert s.stdout.read().splitlines() == ['up', f'stopped by {ORPHANED} 0']


def test_the_run_reports_the_cause_not_the_nodes_that_followed_it():
    from rlt_bringup.graph import _cause_first, root_cause
    from rlt_common.stopping import FOLLOWED
    aborts = [('actuator_node', f'{FOLLOWED} (operator stop (rlt/stop)): ... at rest'),
              ('numerical_node', 'restart_node aborted: operator stop (rlt/stop)'),
              ('restart_node', 'operator stop (rlt/stop) (6722 samples, 2 loadings, 0 repeats)')]
    assert root_cause(aborts) == aborts[2]
    assert [s for s, _ in _cause_first(aborts)] == ['restart_node', 'actuator_node', 'numerical_node']
    # a node's own abort is the cause, whoever reports after it
    own = [('actuator_node', 'command velocity 0.6 m/s exceeds the velocity limit 0.5 m/s (cycle 3, sample 40, +2)'),
           ('restart_node', 'actuator aborted: command velocity 0.6 m/s exceeds ...')]
    assert root_cause(own) == own[0]
    # only consequences (the cause's own status was lost): the first is reported, not nothing
    assert root_cause(aborts[:2]) == aborts[0] and _cause_first([]) == []


def test_a_signal_to_the_whole_graph_is_the_cause_not_the_first_process_it_stopped():
    """ros2 launch passes its SIGINT to every process (and a terminal's Ctrl-C reaches a whole process group):
    the recorder's abort came first, but the cause is the signal."""
    from rlt_bringup.graph import _cause_first, root_cause
    from rlt_common.stopping import GROUP, group_signal
    aborts = [('recorder_node', 'recorder_node stopped by SIGINT: the test is stopped'),
              ('restart_node', 'recorder_node aborted: recorder_node stopped by SIGINT: the test is stopped'),
              ('numerical_node', 'numerical_node stopped by SIGINT'),
              ('actuator_node', "followed the restart node's stop (...): at rest")]
    assert group_signal(aborts) == ('SIGINT', ['recorder_node', 'numerical_node'])
    src, msg = root_cause(aborts)
    assert src == GROUP and msg.startswith('stopped by SIGINT, sent to the whole graph') and 'numerical_node' in msg
    assert _cause_first(aborts)[0] == (src, msg) and _cause_first(aborts)[1:] == aborts
    # one process stopped by a signal is that process's stop; the death of rlt is no signal of the graph's
    assert root_cause(aborts[:2]) == aborts[0]
    orphaned = [('numerical_node', 'numerical_node stopped by the death of rlt (its supervisor)'),
                ('restart_node', 'restart_node stopped by the death of rlt (its supervisor)')]
    assert group_signal(orphaned) is None and root_cause(orphaned) == orphaned[0]
    # two different signals to two processes: each its own; the first is the cause
    two = [('numerical_node', 'numerical_node stopped by SIGTERM'), ('restart_node', 'restart_node stopped by SIGINT')]
    assert root_cause(two) == two[0]


HANGS = '''
import sys, time
from rlt_common.stopping import StopSignals
s = StopSignals(prog='child', quiet=True).install()
def hang_here_on_exit():
    print('up', flush=True)
    while True:  # a stop signal is counted, and changes nothing: as a node stuck in its cleanup
        time.sleep(0.01)
hang_here_on_exit()
'''


def test_a_process_hanging_on_exit_gets_its_stop_signal_then_its_stacks_written_then_sigkill(tmp_path):
    from rlt_bringup.processes import Proc, stragglers
    log_path = tmp_path / 'child.log'
    log = log_path.open('wb')
    child = subprocess.Popen([sys.executable, '-c', HANGS], stdout=subprocess.PIPE, stderr=log)
    assert child.stdout is not None and child.stdout.readline().strip() == b'up'
    p = Proc('hanging_node', child, log)
    t0 = time.monotonic()
    stragglers([p], stopped_at=t0 - 1.0, bound=0.3)  # told to stop 1 s ago, bound 0.3 s: its stop signal now
    assert p.signalled is not None and p.alive
    deadline = t0 + 10.0
    while p.alive:
        assert time.monotonic() < deadline
        stragglers([p], stopped_at=t0 - 1.0, bound=0.3)
        time.sleep(0.02)
    log.close()
    assert p.returncode == -signal.SIGKILL
    assert time.monotonic() - t0 >= 0.3  # not killed before its bound
    text = log_path.read_text()
    assert 'hang_here_on_exit' in text and 'Current thread' in text  # where it hung, from faulthandler
