"""The dashboard's core (pure Python, numpy): it takes the graph's messages as they come, live or from a bag,
keeps what the page shows, bounded whatever the test's length, and makes the page's snapshot.

Messages are message-like objects with the fields of ``rlt_msgs`` (rclpy's, or ``rosbags``' read from a bag),
each given with ``t``, when it was received (s, on the feeder's clock: monotonic live, the bag's receive time
from a bag); ages are measured on that clock too. One run (session) is shown at a time: the state follows the
newest session whose nodes announce their start-up, unless it is given one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rlt_dashboard.run_facts import PlanFacts, RunFacts, facts_from_config
from rlt_dashboard.series import FloatArray
from rlt_dashboard.stream_view import PHASE_NAMES, StreamView

#: ``TestStatus.STATE_*`` by number.
STATE_NAMES = {0: 'starting', 1: 'ready', 2: 'running', 3: 'finished', 4: 'aborted'}
RUNNING, FINISHED, ABORTED = 2, 3, 4
#: The graph's nodes, in the order the page lists them.
NODES = ('numerical_node', 'restart_node', 'actuator_node', 'recorder_node', 'rlt_monitor')
#: Fields of a restoring force the views keep, in order.
_FORCE_FIELDS = ('force', 'displacement', 'command', 'attempts', 'repeatability_error', 'flagged', 'repeats',
                 'tracking_rms', 'desired_rms')


@dataclass
class NodeSeen:
    """What was last heard of one node (times on the feeder's clock, s)."""

    state: int = -1
    message: str = ''
    status_at: float = math.nan
    heartbeat_at: float = math.nan


class DashboardState:
    """Everything the page shows of one run.

    Args:
        session: The session to show; 0: follow the newest run in the domain.
        capacity: Most samples kept of a cycle.
        max_points: Most points of a per-step series sent to the page.
    """

    def __init__(self, session: int = 0, capacity: int = 2000, max_points: int = 2000) -> None:
        self.follow = session == 0
        self.capacity, self.max_points = capacity, max_points
        self.mode = 'live'
        self.config_text = ''  # the latest run configuration: kept across a new run's start (it may come first)
        self.feed_errors = 0  # messages the core could not take (malformed): counted, shown, never fatal
        self.feed_error = ''
        self.plan: PlanFacts | None = None  # given with the session it belongs to (rlt run --dashboard)
        self.authenticated: bool | None = None  # None: not known (a bag that does not say)
        self._clear(session)

    def _clear(self, session: int) -> None:
        self.session = session
        self.facts = RunFacts()
        self.reference: tuple[FloatArray, FloatArray] | None = None  # (d, R) of steps 0..N
        self.reference_note = 'not computed yet'
        self.nodes: dict[str, NodeSeen] = {}
        self.diagnostics: dict[str, dict[str, Any]] = {}
        self.forces: dict[int, tuple[float, ...]] = {}
        self.targets: dict[int, float] = {}
        self.stream = StreamView(self.capacity)
        self.running_since = math.nan
        self.ended_at = math.nan
        self.restart = (-1, '')  # the restart node's latest (state, message)
        self.aborts: list[tuple[str, str]] = []
        self.lifecycle = ''
        self.recorded: dict[str, int] = {}
        self.published: dict[str, dict[str, int]] = {}
        self.account: dict[str, Any] | None = None
        self.refused: dict[str, dict[str, int]] = {}
        self.stop_request: dict[str, Any] = {}
        self.history_version = 0
        self._series: dict[str, tuple[str, dict[str, Any]]] = {}  # name -> (version, data): built once per version
        self.reference_version = 0
        self.last_t = math.nan
        if self.config_text:
            self.run_config(self.config_text)

    # -- admission ---------------------------------------------------------------------------------------
    def admit(self, msg: Any, t: float, status: bool = False) -> bool:
        """Whether a message belongs to the run shown; a node's start-up status (STARTING, READY) of a new
        session, or the restart node's after its run ended, starts showing that run (when following)."""
        session = int(getattr(msg, 'session', 0))
        if self.follow and status and session and int(msg.state) < RUNNING and (
                session != self.session or (str(msg.source) == 'restart_node' and self.restart[0] >= FINISHED)):
            self._clear(session)  # a new session, or the next run of the same rlt command (it shares the session)
        if session != self.session:
            return False
        self.last_t = t if not math.isfinite(self.last_t) else max(self.last_t, t)
        return True

    # -- the run -----------------------------------------------------------------------------------------
    def run_config(self, text: str) -> None:
        """The run's configuration document (JSON text of ``rlt/run_config``); a bad one is ignored."""
        try:
            doc = json.loads(text)
        except ValueError:
            return
        if isinstance(doc, dict):
            self.config_text = text
            self.facts = facts_from_config(doc)
            self.stream.rolling = self.facts.method == 'rtht'

    def set_reference(self, target: FloatArray, force: FloatArray, note: str = 'computed') -> None:
        """The pure-numerical reference, d and R of steps 0..N (m, N), shapes ``(N + 1,)``."""
        if target.shape != force.shape:
            raise ValueError(f'reference shapes differ: {target.shape} and {force.shape}')
        self.reference = (target, force)
        self.reference_note = note
        self.reference_version += 1

    # -- messages ----------------------------------------------------------------------------------------
    def status(self, msg: Any, t: float) -> None:
        """A ``TestStatus``."""
        if not self.admit(msg, t, status=True):
            return
        src, state = str(msg.source), int(msg.state)
        seen = self.nodes.setdefault(src, NodeSeen())
        if state == ABORTED and seen.state != ABORTED:
            self.aborts.append((src, str(msg.message)))
        seen.state, seen.message, seen.status_at = state, str(msg.message), t
        if src == 'restart_node':
            self.restart = (state, str(msg.message))
            if state == RUNNING and not math.isfinite(self.running_since):
                self.running_since = t
            if state >= FINISHED and not math.isfinite(self.ended_at):
                self.ended_at = t
            if int(msg.total_steps):
                self.facts = _with_total(self.facts, int(msg.total_steps))
            if not self.facts.method and str(msg.method):
                self.stream.rolling = str(msg.method) == 'rtht'

    def heartbeat(self, msg: Any, t: float) -> None:
        """A ``Heartbeat``."""
        if self.admit(msg, t):
            self.nodes.setdefault(str(msg.source), NodeSeen()).heartbeat_at = t

    def transition(self, msg: Any, t: float) -> None:
        """A ``lifecycle_msgs/TransitionEvent`` of the actuator node."""
        self.lifecycle = str(msg.goal_state.label)

    def diagnostics_array(self, msg: Any, t: float) -> None:
        """A ``DiagnosticArray`` (its session is in its authentication, checked live; a bag holds one run's)."""
        from rlt_common.graphauth import AUTH_KEY
        for st in msg.status:
            level = st.level if isinstance(st.level, int) else int.from_bytes(bytes(st.level), 'little')
            self.diagnostics[str(st.name)] = {'level': level, 'message': str(st.message), 'at': t,
                                              'values': {str(kv.key): str(kv.value) for kv in st.values
                                                         if kv.key != AUTH_KEY}}

    def target(self, msg: Any, t: float) -> None:
        """A ``LoadingTarget``."""
        if self.admit(msg, t):
            self.targets[int(msg.step)] = float(msg.displacement)
            self.history_version += 1

    def force(self, msg: Any, t: float) -> None:
        """A ``RestoringForce``."""
        if self.admit(msg, t):
            self.forces[int(msg.step)] = tuple(float(getattr(msg, k)) for k in _FORCE_FIELDS)
            self.history_version += 1

    def setpoints(self, msg: Any, t: float) -> None:
        """A ``SetpointBlock`` of the stream."""
        if self.admit(msg, t):
            self.stream.setpoints(msg, self.facts.sample_period)

    def measurements(self, msg: Any, t: float) -> None:
        """A ``MeasurementBlock`` of the stream."""
        if self.admit(msg, t):
            self.stream.measurements(msg, self.facts.sample_period)

    def abort_block(self, msg: Any, t: float, measured: bool) -> None:
        """A block of the actuator's return to rest (``rlt/abort_setpoints``, ``rlt/abort_measurements``)."""
        if self.admit(msg, t):
            self.stream.abort_block(msg, measured)

    def record_progress(self, msg: Any, t: float) -> None:
        """The recorder's ``RecordProgress``."""
        if self.admit(msg, t):
            self.recorded.update({str(k): int(v) for k, v in zip(msg.topics, msg.recorded, strict=False)})

    def publication_count(self, msg: Any, t: float) -> None:
        """A node's ``PublicationCount`` (at its end)."""
        if self.admit(msg, t):
            self.published[str(msg.node)] = {str(k): int(v) for k, v in zip(msg.topics, msg.counts, strict=False)}

    # -- the snapshot ------------------------------------------------------------------------------------
    def last_step(self) -> int:
        return max(self.forces) if self.forces else 0

    def progress(self, now: float) -> dict[str, Any]:
        """Step, cycle and attempt, test time, elapsed wall time, and the time left by the plan."""
        step, total = self.last_step(), self.facts.total_steps
        cur, _prev = self.stream.current()
        end = self.ended_at if math.isfinite(self.ended_at) else now
        elapsed = end - self.running_since if math.isfinite(self.running_since) else 0.0
        if self.facts.clock == 'realtime':
            # test time is lab time here, and a dashboard that joined late saw the RUNNING status late
            elapsed = max(elapsed, self.stream.test_time)
        if self.plan is not None:
            left = self.plan.left(step, elapsed)
            planned_left = self.plan.planned_left(step)
        else:
            left = (total - step) * elapsed / step if step and total else math.inf
            planned_left = math.nan
        if self.restart[0] >= FINISHED:
            left = 0.0
        return {'step': step, 'total': total, 'cycle': cur.cycle if cur else 0, 'attempt': cur.attempt if cur else 0,
                'phase': PHASE_NAMES.get(cur.phase, '') if cur else '', 'test_time_s': self.stream.test_time,
                'elapsed_s': elapsed, 'left_s': left if math.isfinite(left) else None,
                'planned_left_s': planned_left if math.isfinite(planned_left) else None,
                'planned_test_time_s': self.plan.test_time_s if self.plan else None,
                'state': STATE_NAMES.get(self.restart[0], 'waiting'), 'message': self.restart[1]}

    def health(self, now: float) -> list[dict[str, Any]]:
        """Each node's state, message and heartbeat age (s)."""
        names = [n for n in NODES if n in self.nodes] + sorted(set(self.nodes) - set(NODES))
        out = []
        for n in names:
            s = self.nodes[n]
            age = now - s.heartbeat_at if math.isfinite(s.heartbeat_at) else None
            out.append({'node': n, 'state': STATE_NAMES.get(s.state, '?'), 'message': s.message,
                        'heartbeat_age_s': age, 'lifecycle': self.lifecycle if n == 'actuator_node' else ''})
        return out

    def realtime(self) -> dict[str, Any]:
        """The real-time figures of the latest ``/diagnostics``: buffer, underruns, lateness."""
        play = self.diagnostics.get('actuator_node: playback', {}).get('values', {})
        stream = self.diagnostics.get('restart_node: setpoint stream', {}).get('values', {})

        def num(d: Mapping[str, str], k: str) -> float | None:
            try:
                v = float(d[k])
            except (KeyError, ValueError):
                return None
            return v if math.isfinite(v) else None
        return {'underruns': num(play, 'underruns'), 'buffer_level_samples': num(play, 'buffer_level_samples'),
                'buffer_level_min_samples': num(play, 'buffer_level_min_samples'),
                'buffer_capacity_samples': num(play, 'buffer_capacity_samples'),
                'playback_lateness_p99_s': num(play, 'lateness_p99_s'),
                'playback_deadline_misses': num(play, 'deadline_misses'),
                'stream_lateness_p99_s': num(stream, 'lateness_p99_s'),
                'stream_underruns': num(stream, 'underruns'),
                'tables': {k: {'level': v['level'], 'message': v['message'], 'values': v['values']}
                           for k, v in sorted(self.diagnostics.items())}}

    def recorder(self) -> dict[str, Any]:
        """What the recorder has written, what the nodes announced, and its account once the bag is closed."""
        published: dict[str, int] = {}
        for counts in self.published.values():
            for topic, n in counts.items():
                published[topic] = published.get(topic, 0) + n
        rows = [{'topic': k, 'recorded': v, 'published': published.get(k)} for k, v in sorted(self.recorded.items())]
        return {'progress': rows, 'announced': sorted(self.published), 'account': self.account}

    def abort(self) -> dict[str, Any]:
        """The stop and the return to rest: the cause, whether the specimen is back at rest."""
        act = self.nodes.get('actuator_node', NodeSeen())
        rest = act.state >= FINISHED
        return {'aborted': bool(self.aborts) or self.stream.aborted, 'cause': _first_cause(self.aborts),
                'returning': self.stream.aborted and not rest, 'at_rest': rest,
                'displacement_m': self.stream.last_displacement if math.isfinite(self.stream.last_displacement)
                else None, 'stop_request': self.stop_request}

    def series(self) -> dict[str, dict[str, Any]]:
        """The plots' data, each with a version (the page is sent only those that changed); each is built again
        only when its version changed (a 3700-step history costs tens of ms)."""
        from rlt_dashboard.plots import cycle_series, history_series, return_series
        cur, prev = self.stream.current()
        ret = self.stream.return_trace
        Ts = self.stream.sample_period or self.facts.sample_period
        versions = {'history': (self.history_version, self.reference_version),
                    'cycle': (cur.cycle, cur.attempt, self.stream.version) if cur else None,
                    'prev_cycle': (prev.cycle, prev.attempt, self.stream.version) if prev else None,
                    'return': (len(ret), ret.received)}
        out: dict[str, dict[str, Any]] = {}
        for name, version in versions.items():
            key = json.dumps([self.session, version])
            got = self._series.get(name)
            if got is None or got[0] != key:
                if name == 'history':
                    data = history_series(self.forces, self.targets, self.reference, self.facts.dt, self.max_points)
                elif name == 'return':
                    data = return_series(ret, Ts)
                else:
                    data = cycle_series(cur if name == 'cycle' else prev, Ts)
                got = self._series[name] = (key, {'version': key, **data})
            out[name] = got[1]
        return out

    def snapshot(self, now: float) -> dict[str, Any]:
        """The page's whole state at ``now`` (the feeder's clock, s), JSON-ready."""
        f = self.facts
        return {'mode': self.mode, 'session': f'{self.session:#018x}' if self.session else '',
                'run': f.run, 'case': f.case, 'method': f.method, 'clock': f.clock,
                'authenticated': self.authenticated, 'refused': self.refused,
                'reference': self.reference_note, 'progress': self.progress(now), 'nodes': self.health(now),
                'realtime': self.realtime(), 'limits': self.stream.margins(f.limits), 'recorder': self.recorder(),
                'display_missed': dict(self.stream.missed), 'abort': self.abort(),
                'feed_errors': {'count': self.feed_errors, 'last': self.feed_error},
                'tolerance': f.repeat_tolerance if math.isfinite(f.repeat_tolerance) else None,
                'series': self.series()}


def fed(state: DashboardState, method: Any, msg: Any, t: float) -> None:
    """``method(msg, t)`` of ``state``; a message the core cannot take (malformed: arrays shorter than their
    count...) is counted and shown on the page, never fatal to the thread feeding it."""
    try:
        method(msg, t)
    except Exception as exc:  # noqa: BLE001 - any malformed message: the dashboard goes on with the others
        state.feed_errors += 1
        state.feed_error = f'{exc.__class__.__name__}: {exc}'[:200]


def _with_total(f: RunFacts, total: int) -> RunFacts:
    import dataclasses
    return f if f.total_steps == total else dataclasses.replace(f, total_steps=total)


def _first_cause(aborts: list[tuple[str, str]]) -> str:
    """The abort that stopped the test, as ``rlt`` reports it (``source: message``; ``''`` before any)."""
    from rlt_common.stopping import root_abort
    return ': '.join(root_abort(aborts, set(NODES))) if aborts else ''
