"""One graph across hosts (docs/multi_host.md): what the hosts of a run share, and how the runner checks
the nodes it does not start.

* **Session and key.** A multi-host run takes its session id from a *session file* (``rlt session FILE``,
  copied to every host) and its run key from a key file (``rlt keygen FILE``, mode 0600). A remote node
  joins only that session; the runner marks the file used when its run ends, and refuses a used one: a
  session is one run's.
* **Domain.** Every host names it (``ROS_DOMAIN_ID``); each holds the domain lock of its own host for the
  run (:func:`rlt_bringup.isolation.claim_domain`), as a single-host run does.
* **Discovery.** Fast DDS over UDP (``share/rlt_bringup/config/fastdds_hosts.xml``: no shared memory, which
  containers on one host share only with ``ipc: host``) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``;
  ``ROS_STATIC_PEERS`` (addresses separated by ``;``) where multicast does not pass.
* **The configuration check.** Every node's status carries ``config_hash``
  (:func:`rlt_common.params.config_hash`: its parameters, less the host-local paths, and its run key's
  fingerprint). The runner waits for each remote node's and compares it with the hash of what it would have
  started; on a mismatch it reads the node's parameters through its parameter service and names the first
  that differs (:func:`remote_mismatch`).
"""

from __future__ import annotations

import datetime
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlt_bringup.topology import NODE_NAMES
from rlt_common.errors import ConfigError, RltError
from rlt_common.params import SESSION_MAX, ParamValue, config_hash, first_difference, run_configuration

#: How long the runner waits for the remote nodes to appear with the run's configuration (s).
REMOTE_WAIT = 120.0
#: How long the runner goes on looking for a second node of the same name once the remote nodes are seen (s):
#: four of the participants' announcements (every 0.25 s).
TWIN_SETTLE = 1.0
_USED = 'used'


def parse_remote(text: str) -> tuple[str, ...]:
    """``numerical_node,actuator_node`` -> the remote nodes, checked.

    Raises:
        ConfigError: An unknown or repeated name, or all three (the runner starts the restart node or another).
    """
    names = tuple(n.strip() for n in text.split(',') if n.strip())
    for n in names:
        if n not in NODE_NAMES:
            raise ConfigError('--remote', n, f'not a node of the graph; expected some of {", ".join(NODE_NAMES)}')
    if len(set(names)) != len(names) or not names:
        raise ConfigError('--remote', text, 'give each remote node once')
    if len(names) == len(NODE_NAMES):
        raise ConfigError('--remote', text, 'every node remote: the runner must start at least one of them here')
    return names


def write_session_file(path: Path, force: bool = False) -> int:
    """A new session id in ``path`` (``0x`` and 16 hex digits), returned.

    Raises:
        ConfigError: If ``path`` exists (and not ``force``) or cannot be written.
    """
    from rlt_bringup.isolation import new_session
    session = new_session()
    try:
        with open(path, 'w' if force else 'x', encoding='ascii') as f:
            f.write(f'{session:#018x}\n')
    except FileExistsError:
        raise ConfigError(str(path), '', 'exists; a session file is never overwritten (remove it, or --force)') \
            from None
    except OSError as exc:
        raise ConfigError(str(path), '', f'cannot write the session file: {exc.strerror}') from None
    return session


def read_session_file(path: Path, unused: bool = False) -> int:
    """The session id in ``path``.

    Args:
        unused: Refuse a file a run has marked used (the runner's check: a session is one run's).

    Raises:
        ConfigError: One line naming the file: missing, not a session id, or used.
    """
    try:
        lines = path.read_text(encoding='ascii', errors='replace').split('\n')
    except OSError as exc:
        raise ConfigError(str(path), '', f'cannot read the session file: {exc.strerror} (make one with rlt session '
                                         'FILE)') from None
    text = lines[0].strip()
    try:
        session = int(text, 16) if text.lower().startswith('0x') else -1
    except ValueError:
        session = -1
    if not 1 <= session <= SESSION_MAX:
        raise ConfigError(str(path), '', f'not a session id: {text[:40]!r} (make one with rlt session FILE)')
    used = [ln for ln in lines[1:] if ln.startswith(_USED)]
    if unused and used:
        raise ConfigError(str(path), '', f'this session was {used[-1]}: each run needs a new one (rlt session '
                                         f'{path} --force, then copy it to every host)')
    return session


def mark_session_used(path: Path, out: Path) -> None:
    """Note in the session file that a run has used it (the runner, when its run ends)."""
    stamp = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%dT%H:%M:%SZ')
    try:
        with open(path, 'a', encoding='ascii') as f:
            f.write(f'{_USED} by the run of {out} ending {stamp}\n')
    except OSError:
        pass  # the run is over; a read-only file is the operator's to replace


def required_domain(what: str) -> int:
    """The ``ROS_DOMAIN_ID`` every host of a multi-host run names.

    Raises:
        ConfigError: If it is not set (or not a domain number).
    """
    from rlt_bringup.dds import explicit_domain
    domain = explicit_domain()
    if domain is None:
        raise ConfigError('ROS_DOMAIN_ID', '', f'{what}: set it to the run\'s domain, the same on every host')
    return domain


def expected_hash(node: str, parameters: Mapping[str, Any], key_fingerprint: str) -> tuple[dict[str, ParamValue], str]:
    """The configuration ``node`` must run with (from the run's parameter file) and its hash."""
    from rlt_bringup.case import NODE_SPECS
    configuration = run_configuration(NODE_SPECS[node], parameters[node]['ros__parameters'])
    return configuration, config_hash(configuration, key_fingerprint)


def remote_mismatch(ros_node: Any, executor: Any, node: str, expected: Mapping[str, ParamValue],
                    timeout: float = 5.0) -> str:
    """Why ``node``'s configuration hash differs: its first parameter that differs from ``expected``, read
    through its parameter service (``/<node>/get_parameters``); else (the same parameters) its run key."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    client = ros_node.create_client(GetParameters, f'/{node}/get_parameters')
    try:
        deadline = time.monotonic() + timeout
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not client.service_is_ready():
            return 'its configuration hash differs (its parameter service did not answer)'
        names = list(expected)
        future = client.call_async(GetParameters.Request(names=names))
        while not future.done() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not future.done() or future.result() is None:
            return 'its configuration hash differs (its parameter service did not answer)'
        actual = {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)
                  if v.type != 0}  # PARAMETER_NOT_SET: not declared there
        diff = first_difference(expected, actual)
        return diff or 'its parameters are the same, its run key is another (give every host the same key file)'
    finally:
        ros_node.destroy_client(client)


def twins(ros_node: Any, names: tuple[str, ...]) -> list[str]:
    """Those of ``names`` that two nodes in the domain bear (seen from ``ros_node``): another run's graph."""
    seen = [n for n, _ns in ros_node.get_node_names_and_namespaces()]
    return sorted(n for n in set(seen) & set(names) if seen.count(n) > 1)


def wait_remote(monitor: Any, remote: tuple[str, ...], parameters: Mapping[str, Any], key_fingerprint: str,
                stopping: Callable[[], bool], timeout: float = REMOTE_WAIT) -> dict[str, str]:
    """Wait until every remote node is in the run's session with the run's configuration.

    Returns:
        Each remote node's configuration hash.

    Raises:
        RltError: One line: a node that did not appear within ``timeout`` (with what to check), one whose
            configuration differs (naming the node and its first differing parameter), or a node of the graph
            that two participants in the domain bear (another run, on another host: the host's domain lock
            cannot see it).
    """
    from rlt_bringup.monitor import MONITOR_NAME
    from rlt_bringup.topology import RECORDER_NAME
    graph = (*NODE_NAMES, RECORDER_NAME, MONITOR_NAME)
    expected = {n: expected_hash(n, parameters, key_fingerprint) for n in remote}
    deadline = time.monotonic() + timeout
    seen: dict[str, str] = {}
    settled: float | None = None  # once every remote node is seen: a participant announces itself every 0.25 s
    while (settled is None or time.monotonic() < settled) and not stopping():
        monitor.spin(0.05)
        for name in remote:
            got = monitor.config_hashes.get(name)
            if name in seen or got is None:
                continue
            configuration, want = expected[name]
            if got != want:
                why = remote_mismatch(monitor.node, monitor.executor, name, configuration)
                raise RltError(f'{name}: not the configuration of this run: {why}')
            seen[name] = got
        double = twins(monitor.node, graph)
        if double:
            raise RltError(f'ROS domain {os.environ.get("ROS_DOMAIN_ID", "?")} has two {" and two ".join(double)}: '
                           'another run uses this domain from another host; give each run a domain of its own')
        if settled is None and len(seen) == len(remote):
            settled = time.monotonic() + TWIN_SETTLE
        if settled is None and time.monotonic() > deadline:
            missing = ', '.join(n for n in remote if n not in seen)
            raise RltError(f'{missing}: not in ROS domain {os.environ.get("ROS_DOMAIN_ID", "?")} with this run\'s '
                           f'session within {timeout:.0f} s (start it with rlt node NAME --case ... --session-file '
                           'F --key-file K; check ROS_DOMAIN_ID, the network, ROS_STATIC_PEERS)')
    return seen

def remote_pending(monitor: Any, remote: tuple[str, ...], silence: float) -> bool:
    """Some remote node has not said how it ended and was heard within ``silence`` s (it is still there)."""
    now = time.monotonic()
    return any(not monitor.finished(n) and now - monitor.heard.get(n, -math.inf) < silence for n in remote)


@dataclass(frozen=True)
class MultiHost:
    """What ``rlt run``'s ``--remote``, ``--session-file`` and ``--key-file`` say (all empty: one host)."""

    remote: tuple[str, ...] = ()
    session: int = 0  # 0: draw one
    session_file: Path | None = None
    key_file: Path | None = None  # None: a new run key in params/

    def used(self, out: Path) -> None:
        """The run has ended: its session file is used."""
        if self.session_file is not None:
            mark_session_used(self.session_file, out)


def multi_host_options(remote: str, session_file: Path | None, key_file: Path | None,
                       runs: list[str]) -> MultiHost:
    """Check ``rlt run``'s multi-host options.

    Raises:
        ConfigError: One line: remote nodes without a session file, key file or ``ROS_DOMAIN_ID``, several runs,
            a used session file, a bad key file.
    """
    from rlt_common.graphauth import GraphKey
    key = GraphKey.checked_file(key_file) if key_file is not None else None
    if not remote:
        if session_file is not None:
            raise ConfigError('--session-file', str(session_file), 'is for a run across hosts (with --remote)')
        return MultiHost(key_file=key)
    names = parse_remote(remote)
    if session_file is None or key is None:
        raise ConfigError('--remote', remote, 'a run across hosts needs --session-file and --key-file, the files '
                                              'its remote nodes were started with')
    if len(runs) != 1:
        raise ConfigError('--remote', remote, f'runs one run, the one its remote nodes were started for: give '
                                              f'--method (this case has {", ".join(runs)})')
    required_domain('rlt run --remote')
    return MultiHost(names, read_session_file(session_file, unused=True), session_file, key)
