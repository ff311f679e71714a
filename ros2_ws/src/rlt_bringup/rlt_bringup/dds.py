"""Where a run's executables are and the environment they run in: the DDS settings of the nodes and of
``rlt``'s own participants, the ROS domain given by the user, free loopback ports."""

from __future__ import annotations

import os
from pathlib import Path

from rlt_common.errors import ConfigError, RltError
from rlt_common.stopping import NICE_ENV, SUPERVISOR_ENV


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>``, as ``ros2 run`` finds it.

    Raises:
        RltError: If the package or executable is not installed.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise RltError(f'package {package} is not installed (run scripts/setup.sh)') from exc
    exe = prefix / 'lib' / package / name
    if not exe.is_file():
        raise RltError(f'{exe}: executable not found (run scripts/setup.sh)')
    return exe


def dds_environment(role: str = 'supervisor') -> dict[str, str]:
    """The DDS settings of a run's processes, unless the environment names a Fast DDS profiles file of its own
    (``FASTRTPS_DEFAULT_PROFILES_FILE``).

    Args:
        role: ``hosts`` for every participant of a run across hosts: ``fastdds_hosts.xml`` (UDPv4 on every
            interface, no shared memory) with the SUBNET range (:mod:`rlt_bringup.remote`); ``node`` for the
            node processes: ``share/rlt_bringup/config/fastdds_nodes.xml`` with ROS 2's
            LOCALHOST range (shared memory and loopback UDP; a 50-ms writer heartbeat); ``supervisor`` for
            ``rlt``'s own participants (the monitor, ``rlt stop``, test probes): ``fastdds.xml``, loopback UDP
            only, so that a killed ``rlt`` leaves nothing in ``/dev/shm`` (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
            makes rmw_fastrtps leave the transports to that file, which keeps discovery on loopback).
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        config = Path(get_package_share_directory('rlt_bringup')) / 'config'
    except PackageNotFoundError:
        return {}
    given = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', '')
    if given and Path(given).parent != config:
        return {}  # the user's own profiles: theirs to keep
    name, scope = {'node': ('fastdds_nodes.xml', 'LOCALHOST'),
                   'hosts': ('fastdds_hosts.xml', 'SUBNET')}.get(role, ('fastdds.xml', 'SUBNET'))
    if not (config / name).is_file():
        return {}
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(config / name), 'ROS_AUTOMATIC_DISCOVERY_RANGE': scope}


def free_udp_port() -> int:
    """A UDP port free on the loopback interface now."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def explicit_domain() -> int | None:
    """The ``ROS_DOMAIN_ID`` of the environment when it names one (``None``: ``rlt`` picks a free one).

    Raises:
        ConfigError: If it is set to something that is not a domain number.
    """
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not env:
        return None
    if not env.isdigit() or not 0 <= int(env) <= 232:
        raise ConfigError('ROS_DOMAIN_ID', env, 'expected a ROS domain number 0..232')
    return int(env)


def node_environment(domain: int, hosts: bool = False) -> dict[str, str]:
    """The environment of a run's processes: this one's, in ``domain``, with the nodes' DDS settings (``hosts``:
    those of a run across hosts), unbuffered output (their logs are read while they run), and this process named
    as their supervisor (they stop when it dies, :func:`rlt_common.stopping.watch_supervisor`)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED='1')
    env[SUPERVISOR_ENV] = str(os.getpid())
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET' if hosts else 'LOCALHOST')
    env.update(dds_environment('hosts' if hosts else 'node'))
    env.pop(NICE_ENV, None)  # a niceness is given to a process by name (the recorder's), not inherited
    return env
