"""Test isolation on a shared host: nothing here assumes a ROS domain, a port or a folder is free.

* The in-process (integration) tests run in a ROS domain this session holds: picked and locked exactly as
  ``rlt run`` picks its own (:func:`rlt_bringup.isolation.claim_domain`: no other run's lock, no DDS
  participant of another process on its ports), and released when the session ends.
* The end-to-end tests start ``rlt`` without ``ROS_DOMAIN_ID``, so every run picks and locks its own domain
  and session; they read it from the run's results folder when they need to look at the graph.
* Discovery stays on this host, over UDP only (the runs' own DDS settings).
"""

import os
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'
os.environ.pop('ROS_DOMAIN_ID', None)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

_claim = None


def pytest_configure(config: pytest.Config) -> None:
    global _claim
    from rlt_bringup.graph import dds_environment
    from rlt_bringup.isolation import claim_domain
    os.environ.update(dds_environment())
    _claim = claim_domain(None, {'command': 'pytest', 'case': 'tests', 'runs': 'in-process tests',
                                 'pid': os.getpid(), 'out': str(REPO), 'started': time.time()})
    os.environ['RLT_TEST_DOMAIN'] = str(_claim.domain)


def pytest_unconfigure(config: pytest.Config) -> None:
    if _claim is not None:
        _claim.release()


@pytest.fixture
def case_file() -> Path:
    return SRC / 'rlt_bringup' / 'cases' / 'paper-simulation.yaml'


@pytest.fixture
def record_file() -> Path:
    return SRC / 'rlt_numerical' / 'ground_motions' / 'RSN6_IMPVALL.I_I-ELC180.AT2'
