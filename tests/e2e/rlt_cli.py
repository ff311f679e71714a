"""The rlt command as the end-to-end tests run it."""

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RLT = REPO / '.venv' / 'bin' / 'rlt'
CASE = REPO / 'ros2_ws/src/rlt_bringup/cases/paper-simulation.yaml'


def rlt(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """``.venv/bin/rlt ARGS`` with this session's environment (its ROS domain)."""
    return subprocess.run([str(RLT), *args], capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
