"""Every end-to-end test starts the node executables as processes: they are the suite's long tests (``slow``),
left out of the quick subset (``bash scripts/test.sh -m "not slow"``)."""

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if HERE in Path(item.path).resolve().parents:
            item.add_marker(pytest.mark.slow)
