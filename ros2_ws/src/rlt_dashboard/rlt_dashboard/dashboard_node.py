"""``dashboard_node``: the live dashboard of a run, a ROS 2 node beside the graph that serves a web page.

It subscribes to the graph's statuses, heartbeats, ``/diagnostics``, targets, forces, the setpoint and
measurement blocks, the actuator's return to rest, the recorder's progress and announcements, and the actuator's
lifecycle; the core (:class:`rlt_dashboard.state.DashboardState`) keeps a bounded picture of them, and the page
(:mod:`rlt_dashboard.web`) is served by aiohttp on the main thread while the executor spins on another.

It never loads the graph: the stream subscriptions are best effort (a writer never waits for them, nor resends
to them; what the display misses is counted and shown), the others keep the graph's own reliable profiles whose
writers never block; it answers no service on the graph's path; it runs at the idle scheduling class
(:func:`idle_priority`: only on CPU time nothing else wants).
Its one control, the operator stop, calls ``rlt/stop`` with the token.
"""

# mypy: disallow-untyped-calls=False, warn-return-any=False
# (rclpy glue: rclpy is partly annotated)

from __future__ import annotations

import asyncio
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rlt_common.errors import ConfigError
from rlt_common.scheduling import set_policy
from rlt_dashboard.params import PARAMETERS, DashboardParams
from rlt_dashboard.state import DashboardState, fed

NAME = 'dashboard_node'
#: The stream blocks, for display: best effort, latest 64 (0.64 s of a real-time stream's 10-sample blocks).
DISPLAY_STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64, reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)
#: How often the actuator's lifecycle state is asked (s); transitions also arrive as events.
LIFECYCLE_POLL = 2.0


def idle_priority() -> bool:
    """Run this process (and every thread it starts from now on: call it first) only on CPU time nothing else
    wants (Linux ``SCHED_IDLE``): the dashboard never takes a core from the graph, however busy the host. A busy
    host delays the page, never the test. Returns whether it was applied."""
    policy = getattr(os, 'SCHED_IDLE', None)
    # 'self': the threads started on import (OpenBLAS's) too
    return policy is not None and set_policy('self', policy)


def web_dir() -> Path:
    """The installed page (``share/rlt_dashboard/web``), else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        d = Path(get_package_share_directory('rlt_dashboard')) / 'web'
        if d.is_dir():
            return d
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[1] / 'web'


def read_token(path: str) -> str:
    """The token in ``path`` (one line).

    Raises:
        ConfigError: Missing, unreadable, open to others, or empty (naming ``token_file`` and the file).
    """
    p = Path(path).expanduser()
    try:
        mode = p.stat().st_mode
        text = p.read_text().strip()
    except OSError as exc:
        raise ConfigError(NAME, 'token_file', f'{p}: cannot read ({exc.strerror or exc})') from None
    if mode & 0o077:
        raise ConfigError(NAME, 'token_file', f'{p}: open to other users (mode {mode & 0o777:o}); chmod 600 it')
    if not text or any(c.isspace() for c in text):
        raise ConfigError(NAME, 'token_file', f'{p}: not a token (one word on one line expected)')
    return text


class DashboardNode(Node):
    """The dashboard's ROS side: subscriptions into ``state`` (under ``lock``), the lifecycle poll, the stop."""

    def __init__(self, state: DashboardState, lock: threading.Lock, **kwargs: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.msg import TransitionEvent
        from lifecycle_msgs.srv import GetState
        from std_msgs.msg import String

        from rlt_common import qos, topics
        from rlt_common.graphauth import GraphKey
        from rlt_common.ros import CommandClient, declare_parameters
        from rlt_msgs.msg import (
            Heartbeat,
            LoadingTarget,
            MeasurementBlock,
            PublicationCount,
            RecordProgress,
            RestoringForce,
            SetpointBlock,
            TestStatus,
        )
        super().__init__(NAME, **kwargs)
        self.p = DashboardParams.from_values(declare_parameters(self, PARAMETERS))
        self.state, self.lock = state, lock
        state.capacity, state.max_points = self.p.cycle_points, self.p.history_points
        state.stream.capacity = self.p.cycle_points
        self.key = GraphKey.from_file(Path(self.p.key_file).expanduser()) if self.p.key_file else None
        state.authenticated = self.key is not None
        state.follow, state.session = self.p.session == 0, self.p.session
        if self.p.plan_file:
            from rlt_dashboard.run_facts import read_plan
            state.plan = read_plan(Path(self.p.plan_file).expanduser())
        self.verifiers: dict[str, Any] = {}
        self._reference_for = ''
        self._subs = [
            self._checked(TestStatus, topics.STATUS, state.status, qos.STATUS),
            self._checked(Heartbeat, topics.HEARTBEAT, state.heartbeat, qos.HEARTBEAT),
            self._checked(DiagnosticArray, topics.DIAGNOSTICS, state.diagnostics_array, qos.DIAGNOSTICS),
            self._checked(RecordProgress, topics.RECORD_PROGRESS, state.record_progress, qos.PROGRESS),
            self._checked(PublicationCount, topics.PUBLICATION_COUNTS, state.publication_count, qos.LATCHED),
            self.create_subscription(String, topics.RUN_CONFIG, self._on_config, qos.LATCHED),
            self.create_subscription(TransitionEvent, 'actuator_node/transition_event', self._on_transition, 10),
            self._checked(LoadingTarget, topics.TARGET, state.target, qos.LOCKSTEP),
            self._checked(RestoringForce, topics.RESTORING_FORCE, state.force, qos.LOCKSTEP),
            self._checked(SetpointBlock, topics.SETPOINTS, state.setpoints, DISPLAY_STREAM),
            self._checked(MeasurementBlock, topics.MEASUREMENTS, state.measurements, DISPLAY_STREAM),
            self._checked(SetpointBlock, topics.ABORT_SETPOINTS,
                          lambda m, t: state.abort_block(m, t, measured=False), qos.RECORD),
            self._checked(MeasurementBlock, topics.ABORT_MEASUREMENTS,
                          lambda m, t: state.abort_block(m, t, measured=True), qos.RECORD),
        ]
        # the stop proves itself with the run key, for the session shown (the dashboard follows the newest run)
        self.stop_client = CommandClient(self, topics.STOP, self.key, state.session, NAME)
        self.lifecycle_client = self.create_client(GetState, 'actuator_node/get_state')
        self._get_state = GetState
        self._poll = self.create_timer(LIFECYCLE_POLL, self._ask_lifecycle)

    def _feed(self, method: Any) -> Any:
        """A callback that gives each message to ``method`` of the core, under the lock, stamped now."""
        lock, state = self.lock, self.state

        def cb(msg: Any) -> None:
            with lock:
                fed(state, method, msg, time.monotonic())
        return cb

    def _checked(self, msg_type: type, topic: str, method: Any, profile: Any) -> Any:
        """A subscription that, with the run key, takes only authentic messages (checked on their bytes; a
        replay window, not the nodes' in-order rule: a best-effort reader may miss some)."""
        lock, state = self.lock, self.state
        if self.key is None:
            return self.create_subscription(msg_type, topic, self._feed(method), profile)
        from rclpy.serialization import deserialize_message

        from rlt_common.graphauth import Layout, Verdict, refusals, strip_auth
        from rlt_common.ledger import layout_of
        name = self.resolve_topic_name(topic)
        verifier = self.verifiers[name] = self.key.verifier(name, layout=layout_of(msg_type) or Layout.FIELDS)
        verifiers = self.verifiers

        def raw(data: bytes) -> None:
            ok = verifier.check(data) is Verdict.OK
            with lock:
                if ok:
                    fed(state, lambda m, t: method(strip_auth(deserialize_message(m, msg_type)), t), data,
                        time.monotonic())
                else:
                    state.refused = refusals(verifiers)
        return self.create_subscription(msg_type, name, raw, profile, raw=True)

    def _on_config(self, msg: Any) -> None:
        with self.lock:
            self.state.run_config(msg.data)
        if msg.data != self._reference_for:  # computed once per configuration, off the executor's thread
            self._reference_for = msg.data
            threading.Thread(target=self._compute_reference, args=(msg.data,), daemon=True).start()

    def _compute_reference(self, text: str) -> None:
        import json

        from rlt_dashboard.reference import reference_for
        try:
            got = reference_for(json.loads(text))
        except ValueError:
            got = None
        with self.lock:
            if text != self._reference_for:
                return  # a newer configuration came meanwhile: its own thread sets its reference
            if got is not None:
                self.state.set_reference(*got)
            else:
                self.state.reference_note = 'none for this specimen or configuration'

    def _on_transition(self, msg: Any) -> None:
        with self.lock:
            self.state.lifecycle = str(msg.goal_state.label)

    def _ask_lifecycle(self) -> None:
        if not self.lifecycle_client.service_is_ready():
            return
        fut = self.lifecycle_client.call_async(self._get_state.Request())

        def done(f: Any) -> None:
            res = f.result()
            if res is not None:
                with self.lock:
                    self.state.lifecycle = str(res.current_state.label)
        fut.add_done_callback(done)

    async def stop(self, remote: str) -> tuple[bool, str]:
        """The operator stop: ``rlt/stop`` (a controlled abort); ``(accepted, the restart node's answer)``."""
        if not self.stop_client.service_is_ready():
            return False, 'no restart node offers rlt/stop (has the test ended?)'
        with self.lock:
            self.state.stop_request = {'from': remote, 'answer': 'asked', 'accepted': None}
        with self.lock:
            session = self.state.session
        fut, req = self.stop_client.call_async(session)
        t_end = time.monotonic() + 10.0
        while not fut.done() and time.monotonic() < t_end:
            await asyncio.sleep(0.05)
        res = fut.result() if fut.done() else None
        ok, text = (bool(res.success), str(res.message)) if res is not None else (False, 'the restart node did not '
                                                                                    'answer within 10 s')
        if res is not None and not self.stop_client.trusted(req, res):
            ok, text = False, "the answer did not come from the run's graph (run key): the test may still be running"
        with self.lock:
            self.state.stop_request = {'from': remote, 'answer': text, 'accepted': ok}
        self.get_logger().warning(f'operator stop from {remote}: {text}')
        return ok, text


class LockedSource:
    """The web side's view of the state: a snapshot under the lock, on the monotonic clock."""

    def __init__(self, state: DashboardState, lock: threading.Lock, now: Any = time.monotonic) -> None:
        self.state, self.lock, self.now = state, lock, now

    def snapshot(self) -> dict[str, Any]:
        with self.lock:
            return self.state.snapshot(self.now())


def announce(bind: str, port: int, token: str, url_file: str, out: Any = sys.stdout) -> str:
    """Say where the page is (the URL with the token, which enables the controls); write ``url_file``."""
    if bind in ('0.0.0.0', '::'):  # every interface: the name others reach this host by
        import socket
        bind = socket.gethostname()
    host = f'[{bind}]' if ':' in bind else bind
    url = f'http://{host}:{port}/'
    if url_file:
        p = Path(url_file)
        tmp = p.with_name(p.name + '.tmp')
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, 'w') as f:
                f.write(f'{url}?token={token}\n')
            os.replace(tmp, p)
        except OSError as exc:
            from rlt_dashboard.web import DashboardError
            raise DashboardError(f'{p}: cannot write the URL ({exc.strerror or exc})') from None
        # the token is in that file (mode 0600) only: this output may be a log others can read
        print(f'rlt dashboard: {url} (the URL with the token to control: {p})', file=out, flush=True)
    else:
        print(f'rlt dashboard: {url}?token={token}  (read-only without the token: {url})', file=out, flush=True)
    return url


def serve_node(node: DashboardNode, token: str, should_stop: Any) -> None:
    """Spin ``node`` on a thread and serve its page on this one until ``should_stop()``."""
    from rclpy.experimental import EventsExecutor

    from rlt_dashboard.web import is_local, make_app, serve
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    ending = threading.Event()

    def spin() -> None:
        while not ending.is_set() and node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    spinner = threading.Thread(target=spin, name='ros', daemon=True)
    spinner.start()
    p = node.p
    app = make_app(LockedSource(node.state, node.lock), web_dir(), token, node.stop, p.update_period,
                   local=is_local(p.bind))
    try:
        asyncio.run(serve(app, p.bind, p.port, lambda port: announce(p.bind, port, token, p.url_file),
                          lambda: should_stop() or not node.context.ok()))
    finally:
        ending.set()
        spinner.join(timeout=2.0)  # an executor is shut down only once it no longer spins
        if not spinner.is_alive():
            executor.shutdown(timeout_sec=1.0)


def main(args: list[str] | None = None) -> int:
    """``ros2 run rlt_dashboard dashboard_node [--ros-args ...]``: serve until SIGINT or SIGTERM (exit 0; under
    ``rlt run``, until SIGTERM or the death of rlt: it outlives the terminal's Ctrl-C to show the return to rest)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from rlt_common.errors import RltError
    from rlt_common.ros import log_one_line_error
    from rlt_common.stopping import StopSignals, watch_supervisor
    from rlt_dashboard.web import new_token
    idle_priority()
    signals = StopSignals(prog=NAME, quiet=True).install()
    supervised = watch_supervisor()

    def should_stop() -> bool:
        if not supervised:
            return signals.requested
        # Started by rlt: a Ctrl-C of the terminal reaches the whole group, and the page must go on showing the
        # return to rest it starts; rlt ends the dashboard with SIGTERM once the graph has stopped (or by dying).
        return signals.exit_now or signals.orphaned or 'SIGTERM' in signals.names
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        lock = threading.Lock()
        node = DashboardNode(DashboardState(), lock)
        token = read_token(node.p.token_file) if node.p.token_file else new_token()
        serve_node(node, token, should_stop)
        return 0
    except RltError as exc:
        log_one_line_error(NAME, exc)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
