"""A recorded test in the dashboard (``rlt dashboard BAG``; no ROS): the bag's messages fed to the same core as a
live graph's, in the bag's order, on the bag's receive times.

The small topics (statuses, targets, forces, diagnostics, the configuration) are read first, so the page shows
the test's history at once; the streams (tens of millions of samples for a long test) follow on a thread of
their own, and the cycle views fill in as they are read: the last cycle is the one shown at the end.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rlt_dashboard.state import DashboardState, fed

#: Topic -> the core's method for it, for the small topics read first.
_FIRST: dict[str, Callable[[DashboardState, Any, float], None]] = {
    '/rlt/status': DashboardState.status, '/rlt/heartbeat': DashboardState.heartbeat,
    '/diagnostics': DashboardState.diagnostics_array, '/rlt/target': DashboardState.target,
    '/rlt/restoring_force': DashboardState.force, '/rlt/record_progress': DashboardState.record_progress,
    '/rlt/publication_counts': DashboardState.publication_count,
    '/actuator_node/transition_event': DashboardState.transition,
}
_STREAMS = ('/rlt/setpoints', '/rlt/measurements', '/rlt/abort_setpoints', '/rlt/abort_measurements')


class BagFeed:
    """One bag read into a :class:`DashboardState` (guarded by ``lock``).

    Args:
        bag: The bag directory.
        state: The core to fill (its session is taken from the bag's restart node).
        lock: The lock the web side reads the state under.

    Raises:
        BagError: The bag cannot be read (one line naming it).
    """

    def __init__(self, bag: Path, state: DashboardState, lock: threading.Lock) -> None:
        from rlt_analysis.bag import BagSource
        self.source = BagSource(bag)
        self.state, self.lock = state, lock
        self.done = threading.Event()
        self.error = ''
        self.end_t = 0.0
        state.mode = 'bag'

    def read_first(self) -> None:
        """The configuration, the reference, the small topics and the recorder's account (in the caller)."""
        s, src = self.state, self.source
        cfg = src.run_config()
        sessions = [int(m.session) for _t, _ts, m in src.messages({'/rlt/status'} & set(src.topics)) if m.session]
        with self.lock:
            if sessions:  # the bag's run (the recorder kept one session)
                s.follow, s.session = False, sessions[0]
            for _topic, ts, msg in src.messages(set(_FIRST) & set(src.topics)):
                t = ts * 1e-9
                self.end_t = max(self.end_t, t)
                fed(s, lambda m, tt, f=_FIRST[_topic]: f(s, m, tt), msg, t)
            if cfg is not None:
                import json
                s.run_config(json.dumps(cfg))
            acc = src.recording_account()
            if acc is not None:
                from rlt_recorder.recording import summary_line
                s.account = {'summary': summary_line(acc), 'lossless': bool(acc.get('lossless')),
                             'lost_messages': acc.get('lost_messages')}
            auth = acc.get('authenticated_nodes') if acc else None
            s.authenticated = bool(auth) and all(auth.values()) if isinstance(auth, dict) else None
        if cfg is not None:
            from rlt_dashboard.reference import reference_for
            got = reference_for(cfg)
            if got is not None:
                with self.lock:
                    s.set_reference(*got)

    def read_streams(self) -> None:
        """The stream blocks (on the caller's thread; :attr:`done` is set at the end, :attr:`error` says why
        it stopped early)."""
        from rlt_common.errors import RltError
        s = self.state
        try:
            for topic, ts, msg in self.source.messages(set(_STREAMS) & set(self.source.topics)):
                t = ts * 1e-9
                with self.lock:
                    if topic == '/rlt/setpoints':
                        fed(s, s.setpoints, msg, t)
                    elif topic == '/rlt/measurements':
                        fed(s, s.measurements, msg, t)
                    else:
                        measured = topic.endswith('measurements')
                        fed(s, lambda m, tt, k=measured: s.abort_block(m, tt, measured=k), msg, t)
        except RltError as exc:
            self.error = str(exc)
        finally:
            self.done.set()

    def start(self) -> threading.Thread:
        """Read the streams on a daemon thread."""
        th = threading.Thread(target=self.read_streams, name='bag-streams', daemon=True)
        th.start()
        return th
