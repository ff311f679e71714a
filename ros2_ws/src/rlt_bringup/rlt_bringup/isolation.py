"""Keeping runs apart on a shared host (pure Python: no rclpy).

* **ROS domain.** ``rlt run`` picks a domain that no live graph on this host uses: it looks at the UDP
  ports bound on the host (a DDS participant of domain *d* binds ports ``7400 + 250 d ...``, whoever
  started it) and holds a host-wide lock for the domain (``flock`` on ``$RLT_LOCK_DIR/domain-<d>.lock``,
  released by the kernel when ``rlt`` dies). An explicit ``ROS_DOMAIN_ID`` that another run holds, or that
  another ROS 2 process uses, is refused with one line naming it.
* **Results folder.** A run locks its results folder (``<out>/.rlt.lock``) while it writes it; a second
  run into the same folder is refused.
* **Session id.** Every run draws a random session id; every ``rlt_msgs`` message carries it and the nodes
  drop (and count) messages of another session, which also fences off stale transient-local samples of an
  earlier run (:mod:`rlt_common.ros`).
"""

from __future__ import annotations

import fcntl
import json
import os
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rlt_common.errors import ConfigError, RltError
from rlt_common.params import SESSION_MAX

LOCK_DIR_ENV = 'RLT_LOCK_DIR'
DEFAULT_LOCK_DIR = Path('/tmp/rlt-locks')
#: Domains ``rlt`` picks from: 0 is every ROS 2 tool's default; with Fast DDS' default port mapping a Linux
#: host has room for domains up to 101 (ports below the ephemeral range).
DOMAINS = range(1, 102)
#: Fast DDS' port mapping: base port, domain gain (RTPS standard).
PORT_BASE, DOMAIN_GAIN = 7400, 250


def new_session() -> int:
    """A random session id, 1 .. 2^63 - 1 (an int64 ROS parameter, a uint64 message field)."""
    return 1 + secrets.randbelow(SESSION_MAX)


def lock_dir() -> Path:
    """The host-wide lock folder (``$RLT_LOCK_DIR``, default ``/tmp/rlt-locks``), created sticky and
    writable by every user, as ``/tmp`` is."""
    d = Path(os.environ.get(LOCK_DIR_ENV) or DEFAULT_LOCK_DIR)
    if not d.is_dir():
        try:
            d.mkdir(parents=True, exist_ok=True)
            os.chmod(d, 0o1777)
        except OSError as exc:
            raise RltError(f'{d}: cannot create the lock folder of rlt runs ({exc.strerror or exc}); set '
                           f'{LOCK_DIR_ENV}') from exc
    return d


@dataclass
class HeldLock:
    """An exclusive ``flock`` held on ``path`` (the open file descriptor ``fd``) until :meth:`release`."""

    path: Path
    fd: int

    def update(self, owner: dict[str, Any]) -> None:
        """Rewrite what the lock file says about its holder."""
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, json.dumps(owner).encode(), 0)

    def release(self) -> None:
        if self.fd >= 0:
            try:
                os.close(self.fd)  # closing drops the lock
            finally:
                self.fd = -1


def try_lock(path: Path, owner: dict[str, Any]) -> HeldLock | None:
    """Take the lock of ``path`` without waiting and write ``owner`` (JSON) into it.

    Returns:
        The held lock, or ``None`` if another process holds it.

    Raises:
        RltError: If the lock file cannot be opened.
    """
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise RltError(f'{path}: cannot open the lock file ({exc.strerror or exc})') from exc
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    try:
        os.fchmod(fd, 0o666)
    except OSError:
        pass  # someone else's file: theirs to keep writable
    lock = HeldLock(path, fd)
    lock.update(owner)
    return lock


def lock_owner(path: Path) -> dict[str, Any]:
    """What the holder of a lock wrote into it (``{}`` if unreadable)."""
    try:
        data = json.loads(path.read_text() or '{}')
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def describe_owner(owner: dict[str, Any]) -> str:
    """``rlt run paper-simulation (run rlt, pid 1234, results /x, since 12:00:01)``."""
    if not owner:
        return 'another rlt run'
    since = time.strftime('%H:%M:%S', time.localtime(float(owner.get('started', 0) or 0)))
    return (f'rlt {owner.get("command", "run")} {owner.get("case", "?")} (run {owner.get("runs", "?")}, '
            f'pid {owner.get("pid", "?")}, results {owner.get("out", "?")}, since {since})')


def bound_udp_ports() -> dict[int, int]:
    """UDP ports bound on this host (in this network namespace): ``{port: socket inode}``."""
    ports: dict[int, int] = {}
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            cols = line.split()
            if len(cols) < 10:
                continue
            try:
                ports[int(cols[1].rsplit(':', 1)[1], 16)] = int(cols[9])
            except (IndexError, ValueError):
                continue
    return ports


def domain_ports(domain: int) -> range:
    """The UDP ports of a DDS domain on this host (discovery and user traffic of up to 120 participants)."""
    start = PORT_BASE + DOMAIN_GAIN * domain
    return range(start, start + DOMAIN_GAIN)


def domain_in_use(domain: int, ports: dict[int, int] | None = None) -> list[int]:
    """Socket inodes bound to ``domain``'s ports (empty: no participant of the domain on this host)."""
    ports = bound_udp_ports() if ports is None else ports
    r = domain_ports(domain)
    return [inode for port, inode in ports.items() if port in r]


def socket_users(inodes: list[int]) -> list[tuple[int, str]]:
    """``(pid, command line)`` of the processes holding these sockets."""
    wanted = {f'socket:[{i}]' for i in inodes}
    out: list[tuple[int, str]] = []
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            links = {os.readlink(fd) for fd in (proc / 'fd').iterdir()}
        except OSError:
            continue
        if links & wanted:
            try:
                cmd = ' '.join((proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace').split())
            except OSError:
                cmd = '?'
            out.append((int(proc.name), cmd))
    return out


@dataclass
class DomainClaim:
    """A ROS domain held for this run: ``lock`` is released when the run ends (or the process dies)."""

    domain: int
    lock: HeldLock

    def release(self) -> None:
        self.lock.release()


def claim_domain(explicit: int | None, owner: dict[str, Any]) -> DomainClaim:
    """Hold a ROS domain that no other run, nor any other DDS participant on this host, uses.

    Args:
        explicit: The domain the user asked for (``ROS_DOMAIN_ID``), or ``None`` to pick a free one.
        owner: What the lock file says about this run (``describe_owner``).

    Raises:
        ConfigError: If the explicit domain is in use, naming the other run or process.
        RltError: If every domain is in use.
    """
    d = lock_dir()
    if explicit is not None:
        lock = try_lock(d / f'domain-{explicit}.lock', owner)
        if lock is None:
            raise ConfigError('ROS_DOMAIN_ID', str(explicit),
                              f'in use by {describe_owner(lock_owner(d / f"domain-{explicit}.lock"))}')
        inodes = domain_in_use(explicit)
        if inodes:
            lock.release()
            users = socket_users(inodes)
            who = '; '.join(f'pid {pid} ({cmd[:120]})' for pid, cmd in users[:3]) or 'a process not visible here'
            raise ConfigError('ROS_DOMAIN_ID', str(explicit), f'in use by another ROS 2 process on this host: {who}')
        return DomainClaim(explicit, lock)
    ports = bound_udp_ports()
    first = os.getpid() % len(DOMAINS)
    for k in range(len(DOMAINS)):
        domain = DOMAINS[(first + k) % len(DOMAINS)]
        if domain_in_use(domain, ports):
            continue
        lock = try_lock(d / f'domain-{domain}.lock', owner)
        if lock is None:
            continue
        if domain_in_use(domain):  # looked again with the lock held: a participant may have appeared
            lock.release()
            continue
        return DomainClaim(domain, lock)
    raise RltError(f'no free ROS domain on this host: {DOMAINS.start}..{DOMAINS.stop - 1} are all in use')


def lock_results(out: Path, owner: dict[str, Any]) -> HeldLock:
    """Hold the results folder ``out`` (``<out>/.rlt.lock``) for this run.

    Raises:
        ConfigError: If another run is writing it, naming that run.
    """
    path = out / '.rlt.lock'
    lock = try_lock(path, owner)
    if lock is None:
        raise ConfigError(str(out), '', f'results folder in use by {describe_owner(lock_owner(path))}')
    return lock


def live_runs() -> list[dict[str, Any]]:
    """The runs holding a domain on this host now (their lock files' contents, with ``domain``)."""
    out: list[dict[str, Any]] = []
    try:
        paths = sorted(lock_dir().glob('domain-*.lock'))
    except RltError:
        return out
    for path in paths:
        number = path.stem.split('-', 1)[1]
        if not number.isdigit():
            continue
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            # A shared lock probes without writing: it fails only while a run holds the exclusive one.
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = lock_owner(path)
            owner['domain'] = int(number)
            out.append(owner)
        finally:
            os.close(fd)
    return out
