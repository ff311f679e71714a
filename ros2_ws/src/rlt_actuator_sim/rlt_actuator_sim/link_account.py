"""What the bridge's side of the controller link counts and how it is set: the link statistics (which reach
``/diagnostics`` and the run's ``metrics.json``), the refusals by reason with their rate-limited log and the
sustained-refusal abort, and the link's options beyond the transport (authentication, the checks).

Refused is what the bridge will not act on (malformed, unauthenticated, replayed, from a stranger): a sustained
rate of it is a broken or hostile link and aborts. Discarded is what the protocol expects and recovers
(duplicates, feedback outside the block awaited): counted, never an abort.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rlt_actuator_sim.linkauth import LinkKey
from rlt_common.errors import SafetyError

#: Refusal reasons the bridge counts (``DatagramError.reason`` and the link's own).
REFUSALS = ('short', 'magic', 'version', 'type', 'length', 'empty', 'block', 'non_finite', 'flags', 'no_key', 'bad_tag',
            'unauthenticated', 'replayed', 'stranger', 'direction', 'repeated')
#: Dropped as the protocol expects (a network duplicate, or a replay within the window: harmless either way):
#: counted, never logged, never part of the refusal rate.
BENIGN = frozenset({'repeated'})


@dataclass
class BridgeStats:
    """Link counters of one bridge (both directions).

    Attributes:
        sent: Datagrams sent. received: datagrams received and accepted. malformed: refused on decode (all
        reasons but authentication). refused: refused datagrams by reason (:data:`REFUSALS`). resent:
        commands, upload blocks or feedback requests sent again. duplicates: feedback samples received
        twice. stale: feedback for samples outside the block awaited. reordered / seq_gaps: from the
        controller's sequence numbers. nacks: refusals received, by reason in ``nack_reasons``. timeouts:
        waits that ran out. trajectories: uploads started. round_trip_max_s: longest time from a block's write
        to its last feedback (s). version: the protocol version of the session (0 before one).
        timing_windows / timing_suspect: feedback-timing windows judged, and those that found feedback
        answering its own command (section 3). timing_z / timing_rho: the last window's statistic (NaN before).
    """

    sent: int = 0
    received: int = 0
    malformed: int = 0
    refused: dict[str, int] = field(default_factory=dict)
    resent: int = 0
    duplicates: int = 0
    stale: int = 0
    reordered: int = 0
    seq_gaps: int = 0
    nacks: int = 0
    nack_reasons: dict[str, int] = field(default_factory=dict)
    timeouts: int = 0
    trajectories: int = 0
    round_trip_max_s: float = 0.0
    version: int = 0
    timing_windows: int = 0
    timing_suspect: int = 0
    timing_z: float = math.nan
    timing_rho: float = math.nan

    @property
    def refused_total(self) -> int:
        """Refusals but the benign ones (:data:`BENIGN`)."""
        return sum(n for k, n in self.refused.items() if k not in BENIGN)

    def flat(self) -> dict[str, float | int | str]:
        """The counters as ``/diagnostics`` key-values (refusals as ``refused_<reason>``)."""
        out: dict[str, float | int | str] = {
            'protocol_version': self.version, 'datagrams_sent': self.sent, 'datagrams_received': self.received,
            'refused': self.refused_total, 'malformed': self.malformed, 'resent': self.resent,
            'timeouts': self.timeouts, 'duplicates': self.duplicates, 'stale': self.stale,
            'reordered': self.reordered, 'sequence_gaps': self.seq_gaps, 'nacks': self.nacks,
            'trajectories': self.trajectories, 'round_trip_max_s': self.round_trip_max_s,
            'timing_windows': self.timing_windows, 'timing_suspect': self.timing_suspect,
            'timing_z': self.timing_z, 'timing_rho': self.timing_rho}
        out.update({f'refused_{k}': v for k, v in sorted(self.refused.items())})
        out.update({f'nack_{k}': v for k, v in sorted(self.nack_reasons.items())})
        return out


@dataclass(frozen=True)
class LinkOptions:
    """The link's settings beyond the transport (the actuator node's ``controller_*`` parameters).

    Attributes:
        key: The lab key (protocol version 2), or None (version 1, unauthenticated).
        allow_v1: Version 1 to a controller that is not on loopback (else refused before anything is sent).
        initial_position: The case's initial displacement (m): WELCOME must declare it (NaN: not checked).
        initial_tolerance: Largest difference accepted there (m).
        refusal_limit: Fraction of the datagrams received over ``refusal_window`` that may be refused before
            the test aborts (at least ``refusal_min`` of them).
        refusal_window: Window of that rate (s). refusal_min: refusals that must be in it to abort.
        timing_check: Check the feedback timing from the data (section 3.3) during the test.
        timing_windows: Consecutive windows whose verdict is abort that abort the test.
        log: Where the rate-limited refusal lines go (one line each).
        log_interval: Seconds between two lines of one reason.
    """

    key: LinkKey | None = None
    allow_v1: bool = False
    initial_position: float = math.nan
    initial_tolerance: float = 1e-4
    refusal_limit: float = 0.5
    refusal_window: float = 1.0
    refusal_min: int = 20
    timing_check: bool = True
    timing_windows: int = 2
    log: Callable[[str], None] = field(default=lambda line: print(line, file=sys.stderr, flush=True))
    log_interval: float = 1.0


class RefusalLog:
    """Counts refused datagrams by reason into ``stats.refused``, logs them at most once per ``log_interval``
    per reason (with the count since the last line), and aborts on a sustained refusal rate.

    Args:
        stats: The link's counters.
        options: The link's options (limits and the log).
        where: The controller's address, as the lines name it.
    """

    def __init__(self, stats: BridgeStats, options: LinkOptions, where: str) -> None:
        self.stats = stats
        self.o = options
        self.where = where
        self._last_line: dict[str, tuple[float, int]] = {}  # reason: (when its last line was, count then)
        self._window = (time.monotonic(), 0, 0)             # (start, refused, received) at the window's start
        self._previous = (0, 0)                             # the last full window: (refused, received)

    def refuse(self, reason: str, message: str) -> None:
        """One refused datagram.

        Raises:
            SafetyError: When the refusals of the last window pass the limit, naming the commonest reason.
        """
        n = self.stats.refused.get(reason, 0) + 1
        self.stats.refused[reason] = n
        if reason in BENIGN:
            return
        now = time.monotonic()
        when, count = self._last_line.get(reason, (-math.inf, 0))
        if now - when >= self.o.log_interval:
            more = f' ({n - count - 1} more since the last line)' if n - count > 1 and count else ''
            self.o.log(f'controller link {self.where}: refused a datagram ({reason}): {message}{more}; '
                       f'{n} refused for this reason so far')
            self._last_line[reason] = (now, n)
        self.check(now)

    def check(self, now: float) -> None:
        """Roll the window and abort on a sustained refusal rate."""
        start, ref0, rec0 = self._window
        refused, received = self.stats.refused_total, self.stats.received
        if now - start >= self.o.refusal_window:
            self._previous = (refused - ref0, received - rec0)
            self._window = (now, refused, received)
            start, ref0, rec0 = self._window
        # the current window and the last full one: a burst on the window's edge is seen whole
        bad = refused - ref0 + self._previous[0]
        total = bad + received - rec0 + self._previous[1]
        if bad >= self.o.refusal_min and bad > self.o.refusal_limit * total:
            reason = max((k for k in self.stats.refused if k not in BENIGN), key=lambda k: self.stats.refused[k])
            raise SafetyError(f'controller link {self.where}: {bad} of the last {total} datagrams refused (limit '
                              f'{self.o.refusal_limit:.0%}), most for {reason} ({self.stats.refused[reason]} in all): '
                              'a broken or hostile link')
