"""``rlt run --dashboard``: the live dashboard (``dashboard_node``, :mod:`rlt_dashboard`) beside each run.

One dashboard process per run, on the same address for every run of the command: it shows that run's session
only, checks its messages with that run's key, and knows its lab-time plan; the page reconnects by itself when
the next run's dashboard comes up. It runs in the idle scheduling class (it never takes a core from the graph,
:func:`rlt_dashboard.dashboard_node.idle_priority`), and it stops when the run's graph has stopped (or with
``rlt``, whatever kills it).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rlt_common.errors import ConfigError, RltError

if TYPE_CHECKING:
    from rlt_bringup.plan import RunPlan
    from rlt_bringup.processes import Launcher, Proc

#: How long ``rlt`` waits for the dashboard to say where it serves, before it says it could not (s).
URL_TIMEOUT = 20.0
DEFAULT_ADDRESS = '127.0.0.1:8765'


@dataclass(frozen=True)
class DashboardSpec:
    """Where every run's dashboard serves, and the token file of its controls (mode 0600)."""

    bind: str
    port: int
    token_file: Path
    folder: Path  # the results folder's params/: each run's plan, parameters and URL


def parse_address(text: str) -> tuple[str, int]:
    """``[ADDRESS:]PORT`` (``--dashboard``'s value) as ``(address, port)``; the address defaults to loopback.

    Raises:
        ConfigError: Not a port 0..65535, or an empty address (naming ``--dashboard`` and the value).
    """
    host, sep, port = text.rpartition(':')
    host = host.strip('[]') if sep else '127.0.0.1'
    if not port.isdigit() or not 0 <= int(port) <= 65535 or not host:
        raise ConfigError('--dashboard', text, 'expected [ADDRESS:]PORT, e.g. 8765 or 0.0.0.0:8765 (0: a free port)')
    return host, int(port)


def dashboard_spec(value: str | None, out: Path, plans: dict[str, RunPlan], realtime: dict[str, bool]
                   ) -> DashboardSpec | None:
    """The command's dashboard (``None`` without ``--dashboard``): its token file, and each planned run's plan
    (``params/<run>.plan.json``), written now."""
    if value is None:
        return None
    import json

    from rlt_dashboard.run_facts import plan_document
    from rlt_dashboard.web import checked_token
    bind, port = parse_address(value)
    folder = out / 'params'
    token_file = folder / 'dashboard.token'
    token = checked_token(os.environ.get('RLT_DASHBOARD_TOKEN', ''), 'RLT_DASHBOARD_TOKEN', '')
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _private(token_file, token + '\n')
        for m, p in plans.items():
            doc = plan_document(p.test_time_s, p.load_samples, realtime.get(m, False), p.progress)
            (folder / f'{m}.plan.json').write_text(json.dumps(doc))
    except OSError as exc:
        raise ConfigError(str(folder), '--dashboard', f'cannot write the dashboard\'s files ({exc.strerror or exc})') \
            from None
    return DashboardSpec(bind, port, token_file, folder)


def _private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, 'w') as f:
        f.write(text)
    os.chmod(path, 0o600)  # an older file's mode is kept by O_CREAT


def start_dashboard(spec: DashboardSpec, launcher: Launcher, tag: str, label: str, session: int,
                    key_file: Path) -> Proc | None:
    """Start the run's dashboard; a thread says its URL once it serves (or why it could not). A dashboard that
    cannot start is said in one line and the test goes on without it (``None``)."""
    try:
        return _start(spec, launcher, tag, label, session, key_file)
    except (OSError, RltError) as exc:
        print(f'rlt: {label}: warning: the dashboard did not start ({exc}); the test goes on without it',
              file=sys.stderr, flush=True)
        return None


def _start(spec: DashboardSpec, launcher: Launcher, tag: str, label: str, session: int, key_file: Path) -> Proc:
    from rlt_bringup.dds import dds_environment, executable
    plan = spec.folder / f'{label}.plan.json'
    url_file = spec.folder / f'{tag}.dashboard_url'
    url_file.unlink(missing_ok=True)
    params = spec.folder / f'{tag}.dashboard.yaml'
    params.write_text(yaml.safe_dump({'dashboard_node': {'ros__parameters': {
        'bind': spec.bind, 'port': spec.port, 'token_file': str(spec.token_file), 'session': session,
        'key_file': str(key_file), 'plan_file': str(plan) if plan.is_file() else '', 'url_file': str(url_file)}}},
        sort_keys=False))
    cmd = [str(executable('rlt_dashboard', 'dashboard_node')), '--ros-args', '--params-file', str(params),
           '--log-level', 'warn']
    # UDP only, as rlt's own participants: a reader that falls behind then only loses datagrams; over shared
    # memory it held the writers' buffers, and the accelerated graph ran 1.8 times slower beside it (measured)
    env = dds_environment('hosts' if launcher.env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'SUBNET' else 'supervisor')
    proc = launcher.launch('dashboard_node', cmd, env)
    threading.Thread(target=_say_url, args=(proc, url_file, launcher.log_file('dashboard_node'), label),
                     daemon=True).start()
    return proc


def _say_url(proc: Proc, url_file: Path, log: Path, label: str) -> None:
    t_end = time.monotonic() + URL_TIMEOUT
    while time.monotonic() < t_end:
        if url_file.is_file():
            print(f'rlt: {label}: dashboard {url_file.read_text().strip()}', file=sys.stderr, flush=True)
            return
        if not proc.alive:
            break
        time.sleep(0.1)
    why = _last_line(log) or f'no answer within {URL_TIMEOUT:.0f} s'
    print(f'rlt: {label}: warning: the dashboard did not start ({why}); the test goes on without it',
          file=sys.stderr, flush=True)


def _last_line(log: Path) -> str:
    try:
        lines = [ln.strip() for ln in log.read_text(errors='replace').splitlines() if ln.strip()]
    except OSError:
        return ''
    return lines[-1] if lines else ''


#: Once the graph has stopped, its dashboard runs at the normal priority this long (s) before it is stopped: on a
#: busy host the idle class had left it behind (beside a CPU hog a page never showed the return to rest), and the
#: page is pushed every 0.5 s. It exits sooner by itself when rlt is gone.
END_LINGER = 1.5


def normal_priority(pid: int) -> bool:
    """Every thread of process ``pid`` back from the idle class to the normal one (``SCHED_OTHER``): the graph
    has stopped, so the dashboard may catch up on what it was late for. Returns whether any thread was changed."""
    from rlt_common.scheduling import set_policy
    return set_policy(pid, os.SCHED_OTHER)


def end_dashboard(proc: Any) -> None:
    """The run has ended: its dashboard catches up at the normal priority for :data:`END_LINGER`, then stops
    (SIGTERM; killed if it has not exited within 5 s)."""
    import signal
    if proc is None:
        return
    if proc.alive and normal_priority(proc.proc.pid):
        proc.wait(END_LINGER)
    proc.signal(signal.SIGTERM)
    if not proc.wait(5.0):
        proc.kill()
    proc.log.close()
