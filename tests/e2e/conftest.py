"""Fixtures of the end-to-end tests."""

from pathlib import Path

import pytest
from rlt_cli import CASE


@pytest.fixture
def short_cycle_case(tmp_path: Path) -> Path:
    """The paper's case with short cycles (no fixed period, 50-ms reset, 100-ms settle): real-time runs of a
    few cycles take seconds."""
    case = tmp_path / 'rt.yaml'
    case.write_text(CASE.read_text().replace('cycle_period: 38.0 ', 'cycle_period: 0.0  ')
                    .replace('reset_duration: 1.0 ', 'reset_duration: 0.05')
                    .replace('settle_time: 0.0 ', 'settle_time: 0.1 '))
    return case
