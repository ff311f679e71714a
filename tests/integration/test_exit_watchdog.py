"""A node whose exit hangs after its test ended (in its cleanup, a C library, the interpreter's teardown) is
ended by its own watchdog: every thread's stack goes to its log, and it exits with code 1, not after the
supervisor's SIGKILL and not never (``ros2 run``)."""

import os
import subprocess
import sys
import time

NODE = '''
import time
import rclpy.task
from rclpy.node import Node
import rlt_common.ros as ros

ros.EXIT_WATCHDOG = 1.0  # s: short for the test (the nodes use 15 s)


class Ledger:
    def announce(self):
        return True


class EndsThenHangs(Node):
    def __init__(self):
        super().__init__('hanging_node')
        self.done = rclpy.task.Future()
        self.exit_code = 0
        self.ledger = Ledger()
        self.create_timer(0.05, lambda: self.done.set_result(True))  # its test ends at once

    def request_stop(self, reason): pass
    def exit_now(self, reason): pass
    def stop_timeout(self): return 1.0

    def destroy_node(self):
        print('destroying', flush=True)
        while True:  # where a real node hung
            time.sleep(0.01)


raise SystemExit(ros.run_node(EndsThenHangs, 'hanging_node'))
'''


def test_a_node_hanging_after_its_end_is_ended_by_its_watchdog_with_its_stacks_in_its_log(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ['RLT_TEST_DOMAIN'])
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, '-c', NODE], env=env, capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert 'destroying' in r.stdout, r.stdout + r.stderr
    assert r.returncode == 1, r.stderr
    assert 'Timeout (0:00:01)!' in r.stderr and 'destroy_node' in r.stderr  # where it hung
    assert took < 30.0  # the watchdog's 1 s after the end, plus start-up: not a hang
