"""Hosts for the multi-host tests: Linux network namespaces joined by a bridge (in a switch namespace of its
own, so nothing of this host's network is touched), with random loss by nftables on every link.

Each "host" has its own namespace (``eth0``, 10.X.0.k/24, multicast routed on it) and, as a real host would,
its own lock folder. :class:`Hosts` removes every namespace on exit, whatever happened, and a test that
cannot make namespaces here (not root, no ``ip``) is skipped with the reason.
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
from pathlib import Path

NFT = shutil.which('nft') or '/usr/sbin/nft'


def _ip(*args: str, ns: str | None = None, check: bool = True) -> subprocess.CompletedProcess:
    cmd = (['ip', 'netns', 'exec', ns] if ns else []) + list(args)
    return subprocess.run(cmd, capture_output=True, text=True, check=check)


def netns_unavailable() -> str:
    """Why network namespaces cannot be made here ('' when they can)."""
    if os.geteuid() != 0:
        return 'network namespaces need root'
    if shutil.which('ip') is None:
        return 'no ip command (iproute2)'
    name = f'rltprobe{secrets.token_hex(3)}'
    r = subprocess.run(['ip', 'netns', 'add', name], capture_output=True, text=True)
    if r.returncode != 0:
        return f'cannot make a network namespace: {r.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
    return ''


class Hosts:
    """Namespaces ``<tag>-<name>`` on one bridge; use as a context manager (removed on exit).

    Args:
        names: The hosts.
        loss: Percent of packets dropped at random in each direction of each link (nftables ``numgen``).
        multicast: False drops every multicast packet (discovery then needs ``ROS_STATIC_PEERS``).
    """

    def __init__(self, names: list[str], loss: int = 1, multicast: bool = True) -> None:
        self.tag = f'rlt{secrets.token_hex(2)}'
        self.names = names
        self.loss = loss
        self.multicast = multicast
        self.subnet = 10 + secrets.randbelow(200)
        self.addr = {n: f'10.{self.subnet}.0.{i + 2}' for i, n in enumerate(names)}
        self.switch = f'{self.tag}-sw'
        self.made: list[str] = []

    def ns(self, name: str) -> str:
        return f'{self.tag}-{name}'

    def __enter__(self) -> Hosts:
        try:
            self._make()
        except BaseException:
            self.remove()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.remove()

    def _make(self) -> None:
        _ip('ip', 'netns', 'add', self.switch)
        self.made.append(self.switch)
        _ip('ip', 'link', 'add', 'br0', 'type', 'bridge', ns=self.switch)
        _ip('ip', 'link', 'set', 'br0', 'up', ns=self.switch)
        for i, name in enumerate(self.names):
            ns = self.ns(name)
            _ip('ip', 'netns', 'add', ns)
            self.made.append(ns)
            host_end, sw_end = f'{self.tag}h{i}', f'{self.tag}s{i}'
            _ip('ip', 'link', 'add', host_end, 'type', 'veth', 'peer', 'name', sw_end)
            _ip('ip', 'link', 'set', host_end, 'netns', ns, 'name', 'eth0')
            _ip('ip', 'link', 'set', sw_end, 'netns', self.switch)
            _ip('ip', 'link', 'set', sw_end, 'master', 'br0', ns=self.switch)
            _ip('ip', 'link', 'set', sw_end, 'up', ns=self.switch)
            _ip('ip', 'link', 'set', 'lo', 'up', ns=ns)
            _ip('ip', 'addr', 'add', f'{self.addr[name]}/24', 'dev', 'eth0', ns=ns)
            _ip('ip', 'link', 'set', 'eth0', 'up', 'multicast', 'on', ns=ns)
            _ip('ip', 'route', 'add', '224.0.0.0/4', 'dev', 'eth0', ns=ns)
            self._filter(ns)

    def _filter(self, ns: str) -> None:
        rules = ['add table inet rlt',
                 'add chain inet rlt in { type filter hook input priority 0 ; }',
                 'add chain inet rlt out { type filter hook output priority 0 ; }']
        for chain, way in (('in', 'iifname'), ('out', 'oifname')):
            if not self.multicast:
                rules.append(f'add rule inet rlt {chain} {way} "eth0" ip daddr 224.0.0.0/4 counter drop')
            if self.loss:
                rules.append(f'add rule inet rlt {chain} {way} "eth0" numgen random mod 100 < {self.loss} counter drop')
        r = subprocess.run(['ip', 'netns', 'exec', ns, NFT, '-f', '-'], input='\n'.join(rules) + '\n',
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f'nft in {ns}: {r.stderr.strip()}')

    def dropped(self, name: str) -> int:
        """Packets the namespace's nftables rules have dropped so far."""
        r = _ip(NFT, 'list', 'table', 'inet', 'rlt', ns=self.ns(name), check=False)
        return sum(int(w.split()[0]) for w in r.stdout.split('counter packets')[1:])

    def cut(self, name: str) -> None:
        """Take ``name``'s link down (at the switch: its cable is pulled)."""
        i = self.names.index(name)
        _ip('ip', 'link', 'set', f'{self.tag}s{i}', 'down', ns=self.switch)

    def command(self, name: str, cmd: list[str]) -> list[str]:
        """``cmd`` run on host ``name``."""
        return ['ip', 'netns', 'exec', self.ns(name), *cmd]

    def env(self, name: str, base: dict[str, str], lock_root: Path, static_peers: bool = False) -> dict[str, str]:
        """The environment of a process on ``name``: its own lock folder (its own /tmp), static peers if asked."""
        env = dict(base)
        env['RLT_LOCK_DIR'] = str(lock_root / name)
        if static_peers:
            env['ROS_STATIC_PEERS'] = ';'.join(a for n, a in self.addr.items() if n != name)
        else:
            env.pop('ROS_STATIC_PEERS', None)
        return env

    def remove(self) -> None:
        for ns in reversed(self.made):
            subprocess.run(['ip', 'netns', 'pids', ns], capture_output=True)
            pids = subprocess.run(['ip', 'netns', 'pids', ns], capture_output=True, text=True).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), 9)
                except (ProcessLookupError, ValueError):
                    pass
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)
        self.made.clear()


def leftover(tag: str) -> list[str]:
    """Namespaces whose name starts with ``tag`` (none once :class:`Hosts` has exited)."""
    out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    return [ln.split()[0] for ln in out.splitlines() if ln.startswith(tag)]
