"""Headless Chromium (Debian's) driven by Selenium through Debian's chromedriver, as the dashboard tests use it."""

import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]
#: Where the browser tests leave their screenshots (ignored by git).
ARTIFACTS = REPO / 'test-artifacts'
CHROMIUM = shutil.which('chromium') or '/usr/bin/chromium'
CHROMEDRIVER = shutil.which('chromedriver') or '/usr/bin/chromedriver'


def chromium(profile: Path, width: int = 1600, height: int = 2100, idle: bool = False) -> Any:
    """A headless Chromium with a profile of its own (``profile``), no background network; skips the test when
    Chromium or chromedriver is not installed (``scripts/test.sh`` installs both from Debian as root). ``idle``:
    in the idle scheduling class (``chrt --idle 0``), as docs/dashboard.md advises for a page on the graph's host."""
    if not (Path(CHROMIUM).is_file() and Path(CHROMEDRIVER).is_file()):
        pytest.skip('Debian chromium and chromium-driver are not installed (scripts/test.sh installs them as root)')
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    for a in ('--headless=new', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
              '--disable-background-networking', '--disable-component-update', '--disable-sync',
              '--disable-dev-shm-usage', f'--window-size={width},{height}', f'--user-data-dir={profile}'):
        opts.add_argument(a)
    opts.binary_location = CHROMIUM
    if idle:
        wrapper = profile.with_name(profile.name + '-chromium-idle')
        wrapper.write_text(f'#!/bin/sh\nexec chrt --idle 0 {CHROMIUM} "$@"\n')
        wrapper.chmod(0o755)
        opts.binary_location = str(wrapper)
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def wait_for(what: str, probe: Callable[[], Any], timeout: float, every: float = 0.1) -> Any:
    """Poll ``probe`` until it returns something true (returned), failing with ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        got = probe()
        if got:
            return got
        assert time.monotonic() < deadline, f'timed out after {timeout} s waiting for {what}'
        time.sleep(every)


def url_from(path: Path, timeout: float, alive: Callable[[], bool]) -> str:
    """The dashboard's URL once it has written it to ``path``."""
    def probe() -> str:
        assert alive(), f'the process died before it wrote {path}'
        return path.read_text().strip() if path.is_file() else ''
    return wait_for(f'the dashboard URL in {path}', probe, timeout)
