"""The in-process tests' nodes join this test session's own ROS domain (held by tests/conftest.py)."""

import pytest


@pytest.fixture(autouse=True)
def session_domain(monkeypatch: pytest.MonkeyPatch) -> str:
    import os
    domain = os.environ['RLT_TEST_DOMAIN']
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    return domain
