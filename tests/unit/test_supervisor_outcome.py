"""How the supervisor reads a node's death: one that dies while the test runs stops it; one that ended its
test FINISHED and then hung on its exit (killed, or ended by its exit watchdog) is a fault reported beside
complete results, not an abort."""

import subprocess
import sys
from pathlib import Path

import pytest

from rlt_analysis.history import StepHistory
from rlt_bringup.case import load_case
from rlt_bringup.processes import Proc
from rlt_bringup.supervisor import RunOptions, Supervisor
from rlt_msgs.msg import TestStatus

CASE = Path(__file__).resolve().parents[2] / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'


class FakeMonitor:
    """The monitor's view the supervisor asks for: each node's last state, and the aborts heard."""

    def __init__(self, states: dict[str, int]) -> None:
        self.states = {n: (s, '') for n, s in states.items()}
        self.aborts: list[tuple[str, str]] = []
        self.said: list[str] = []
        self.last_step = 3700

    def state(self, n: str) -> int:
        return self.states.get(n, (0, ''))[0]

    def finished(self, n: str) -> bool:
        return self.state(n) >= TestStatus.STATE_FINISHED

    def completed(self, n: str) -> bool:
        return self.state(n) == TestStatus.STATE_FINISHED

    def say_aborted(self, message: str, total: int) -> None:
        self.said.append(message)


def _exited(name: str, code: int, tmp_path: Path) -> Proc:
    """A finished process of ``name`` that exited with ``code`` (negative: killed by that signal)."""
    src = f'import os, signal; os.kill(os.getpid(), {-code})' if code < 0 else f'raise SystemExit({code})'
    p = subprocess.Popen([sys.executable, '-c', src])
    p.wait(timeout=20)
    (tmp_path / 'logs').mkdir(exist_ok=True)
    return Proc(name, p, (tmp_path / 'logs' / f'rlt-{name}.log').open('wb'))


def _supervisor(tmp_path: Path, states: dict[str, int], codes: dict[str, int]) -> Supervisor:
    rc = load_case(str(CASE)).run_config('rlt', duration=1.0)
    sup = Supervisor(rc, tmp_path, RunOptions(record=False))
    sup.monitor = FakeMonitor(states)  # type: ignore[assignment]
    sup.procs = [_exited(n, c, tmp_path) for n, c in codes.items()]
    sup.released, sup.total, sup.t_wall0 = True, 3700, 0.0
    sup.hist = StepHistory.empty(rc.label, 3700, 0.01)
    return sup


F, A = TestStatus.STATE_FINISHED, TestStatus.STATE_ABORTED


@pytest.mark.parametrize('code', [-9, 1])
def test_a_node_that_hangs_on_exit_after_finishing_is_a_fault_not_an_abort(tmp_path, code):
    sup = _supervisor(tmp_path, {'actuator_node': F, 'restart_node': F, 'numerical_node': F},
                      {'actuator_node': 0, 'restart_node': code, 'numerical_node': 0})
    assert not sup.look()  # no stop: the test had ended
    assert sup.monitor.said == []
    info = sup.outcome().info
    assert info['aborted'] is False and info['reason'] == ''
    assert info['exit_faults'] == {'restart_node': {'exit_code': code,
                                                    'log': str(tmp_path / 'logs' / 'rlt-restart_node.log')}}


def test_a_node_killed_while_its_test_runs_stops_the_test(tmp_path):
    sup = _supervisor(tmp_path, {'actuator_node': TestStatus.STATE_RUNNING, 'restart_node': TestStatus.STATE_RUNNING,
                                 'numerical_node': TestStatus.STATE_RUNNING},
                      {'actuator_node': 0, 'restart_node': -9, 'numerical_node': 0})
    assert sup.look()
    assert sup.monitor.said == ['restart_node exited with code -9']
    info = sup.outcome().info
    assert info['aborted'] is True and info['exit_faults'] == {}


def test_a_node_that_ended_aborted_and_was_killed_is_news_too(tmp_path):
    sup = _supervisor(tmp_path, {'actuator_node': A, 'restart_node': A, 'numerical_node': A},
                      {'actuator_node': 1, 'restart_node': -9, 'numerical_node': 1})
    sup.look()
    assert sup.monitor.said == ['restart_node exited with code -9']
    assert sup.outcome().info['exit_faults'] == {}
