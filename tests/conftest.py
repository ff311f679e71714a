"""Test isolation: every test session gets its own ROS domain, discovery stays on this host."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'
os.environ.setdefault('ROS_DOMAIN_ID', str(120 + os.getpid() % 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def case_file() -> Path:
    return SRC / 'rlt_bringup' / 'cases' / 'paper-simulation.yaml'


@pytest.fixture
def record_file() -> Path:
    return SRC / 'rlt_numerical' / 'ground_motions' / 'RSN6_IMPVALL.I_I-ELC180.AT2'
