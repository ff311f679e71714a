"""Which peers are alive, from their heartbeats (pure Python; the rclpy side is
:class:`rlt_common.ros.Heartbeats`).

A peer counts once its first heartbeat has arrived (a peer that never appears is the connection logic's
business: nothing moves before it is there). From then on, silence longer than ``timeout`` means it is
lost (crashed, hung, its host or network gone), unless it said it had finished, or it has been excused for
longer: a peer known to be busy in a way that silences it (the numerical node computing a step with a model
that holds Python's GIL) may be silent for ``timeout`` plus its excuse.

A watcher whose own executor stalled cannot tell a silent peer from heartbeats still queued for it, so a
check that comes late (more than ``timeout / 2`` after the previous one) only re-arms.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PeerWatch:
    """Heartbeat bookkeeping for the peers one node watches.

    Attributes:
        peers: Names watched.
        timeout: Silence after which a peer is lost (s).
    """

    peers: tuple[str, ...]
    timeout: float
    last_seen: dict[str, float] = field(default_factory=dict)
    finished: set[str] = field(default_factory=set)
    excused: dict[str, float] = field(default_factory=dict)
    _last_check: float | None = None

    def excuse(self, name: str, seconds: float) -> None:
        """Allow ``name`` ``seconds`` of silence beyond ``timeout`` from now on (0: none)."""
        if seconds > 0.0:
            self.excused[name] = seconds
        else:
            self.excused.pop(name, None)

    def observe(self, name: str, now: float, finished: bool = False) -> None:
        """A heartbeat of ``name`` arrived at ``now`` (s, monotonic); ``finished``: its last."""
        if name in self.peers:
            self.last_seen[name] = now
            if finished:
                self.finished.add(name)

    def lost(self, now: float) -> list[tuple[str, float]]:
        """Peers silent for longer than ``timeout``: ``(name, silence s)``; empty after a late check."""
        late = self._last_check is not None and now - self._last_check > 0.5 * self.timeout
        self._last_check = now
        if late:
            # This node was stalled: heartbeats may be waiting in its queue. Count from now.
            for name in self.last_seen:
                self.last_seen[name] = max(self.last_seen[name], now - 0.5 * self.timeout)
            return []
        return [(n, now - t) for n, t in self.last_seen.items()
                if n not in self.finished and now - t > self.timeout + self.excused.get(n, 0.0)]
