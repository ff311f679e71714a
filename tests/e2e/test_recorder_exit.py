"""The recorder's exit is never a death by rlt's graph-ended notice (SIGUSR2): rlt sends it when the recorder has not
exited within its grace after the nodes, and on a loaded host the recorder may then be finalizing, after its bag
is closed, when Python has given a handled signal its default action back (a fresh-clone suite saw exit code
-12 so). Here the notice is sent over and over while the recorder stops."""

import os
import signal
import subprocess
import time

import yaml

from rlt_bringup.isolation import claim_domain
from rlt_cli import REPO, run_env

EXE = REPO / 'ros2_ws' / 'install' / 'lib' / 'rlt_recorder' / 'recorder_node'


def test_graph_ended_notices_during_the_recorders_exit_never_kill_it(tmp_path):
    claim = claim_domain(None, {'command': 'test', 'case': 'recorder exit'})
    try:
        bag = tmp_path / 'bag'
        params = tmp_path / 'p.yaml'
        params.write_text(yaml.safe_dump({'recorder_node': {'ros__parameters': {'bag_path': str(bag),
                                                                                'drain_time': 0.0}}}))
        env = run_env(ROS_DOMAIN_ID=str(claim.domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        codes = []
        for _ in range(3):
            if bag.exists():
                import shutil
                shutil.rmtree(bag)
            p = subprocess.Popen([str(EXE), '--ros-args', '--params-file', str(params)], env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            deadline = time.monotonic() + 60
            while not bag.exists():
                assert p.poll() is None and time.monotonic() < deadline, p.communicate()[0]
                time.sleep(0.05)
            time.sleep(0.5)
            p.send_signal(signal.SIGINT)
            while p.poll() is None and time.monotonic() < deadline:
                try:
                    os.kill(p.pid, signal.SIGUSR2)
                except ProcessLookupError:
                    break
                time.sleep(0.002)
            out = p.communicate(timeout=30)[0]
            codes.append(p.returncode)
            assert (bag / 'metadata.yaml').is_file(), out
        assert codes == [130, 130, 130], codes
    finally:
        claim.release()
