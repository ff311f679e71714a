"""The start gate of the graph: what must hold before the actuator is armed and before the test is released,
shared by ``rlt run`` (:mod:`rlt_bringup.graph`) and ``ros2 launch`` (the ``start_gate`` executable); the
processes it waits for are :mod:`rlt_bringup.topology`'s.

1. The recorder has subscribed to every topic the actuator node publishes (its lifecycle ``transition_event``
   is volatile), and says it has the actuator's status in the bag (``RecordProgress.heard``): only then is the
   actuator configured and activated, so the bag holds the arming. The recorder's subscriptions seen from here
   prove nothing of the actuator's side: once the actuator's latched status reached the recorder, the actuator
   has matched the recorder's readers. A fixed grace after the subscriptions were seen (0.3 s) missed the whole
   arming in one of six ``ros2 launch`` runs under a load of 3: the actuator's statuses reached the recorder
   6.9 s in. A bag that still misses a transition says so in its loss account (the actuator announces the
   transition events it published).
2. Every node says READY (and the recorder, when the run is recorded), and the recorder has subscribed to every
   topic the nodes publish: only then is the numerical node asked to start (``rlt/start``).

``ros2 run rlt_bringup start_gate [--no-record] [--no-arm] [--timeout S] [--session N --key-file K]`` does this
once and exits: 0 once the test is released, 2 with a one-line error otherwise (nothing was armed or released
then). With the run key it takes only the run's authentic statuses and proves its start request.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from rlt_bringup.topology import ACTUATOR, ARMING, NODE_NAMES, RECORDER_NAME

__all__ = ['NODE_NAMES', 'RECORDER_NAME', 'actuator_recorded', 'arm', 'ready_to_release', 'recorder_missing',
           'transition']


def recorder_missing(node: Any, nodes: Iterable[str] = NODE_NAMES, recorder: str = RECORDER_NAME) -> list[str]:
    """Topics some of ``nodes`` publish that ``recorder`` has not subscribed to yet (seen from ``node``)."""
    names = set(nodes)
    missing = []
    for topic, _types in node.get_topic_names_and_types():
        pubs = {i.node_name for i in node.get_publishers_info_by_topic(topic)}
        if pubs & names and recorder not in {i.node_name for i in node.get_subscriptions_info_by_topic(topic)}:
            missing.append(topic)
    return missing


def actuator_recorded(node: Any, heard: Iterable[str], recorder: str = RECORDER_NAME) -> bool:
    """The actuator node is up, ``recorder`` has subscribed to every topic it publishes, and ``heard`` (the nodes
    whose statuses the recorder says are in the bag) names it."""
    if ACTUATOR.name not in heard:
        return False
    try:
        mine = node.get_publisher_names_and_types_by_node(ACTUATOR.name, '/')
    except Exception:  # noqa: BLE001 - rclpy raises while the node is not yet in the graph
        return False
    topics = {t for t, _ in mine}
    return bool(topics) and not (topics & set(recorder_missing(node, (ACTUATOR.name,), recorder)))


#: The primary state each lifecycle transition ends in (lifecycle_msgs: configure 1 -> inactive 2, cleanup 2 ->
#: unconfigured 1, activate 3 -> active 3, deactivate 4 -> inactive 2).
GOAL_STATE = {1: 2, 2: 1, 3: 3, 4: 2}
#: A transition request not answered within this long is checked (get_state) and, if not done, sent again (s).
#: In one kill-matrix run under load an activation went unanswered for a minute (the node had configured and
#: then did nothing): a request or response lost while the service's endpoints were still matching fits that;
#: the cause was not established.
RESEND_AFTER = 3.0


def transition(node: Any, executor: Any, target: str, transition_id: int, timeout: float,
               stop: Callable[[], bool] = lambda: False) -> None:
    """Ask a lifecycle node for one transition over its ``change_state`` service.

    A request not answered within :data:`RESEND_AFTER` is checked with ``get_state``: if the node is in the
    transition's goal state already (the request was served, its response lost) that is success; if it is
    still in the state before, the request is sent again.

    Args:
        stop: Polled while waiting: true gives up at once (the run is being stopped).

    Raises:
        RltError: If the service does not answer or the transition fails.
    """
    from lifecycle_msgs.srv import ChangeState, GetState

    from rlt_common.errors import RltError
    client = node.create_client(ChangeState, f'/{target}/change_state')
    state_client = node.create_client(GetState, f'/{target}/get_state')
    names = {1: 'configure', 2: 'cleanup', 3: 'activate', 4: 'deactivate'}
    what = names.get(transition_id, f'lifecycle transition {transition_id}')

    def send() -> Any:
        req = ChangeState.Request()
        req.transition.id = transition_id
        return client.call_async(req)

    def in_goal_state(wait: float) -> bool:
        st = state_client.call_async(GetState.Request())
        until = time.monotonic() + wait
        while not st.done() and time.monotonic() < until and not stop():
            executor.spin_once(timeout_sec=0.02)
        return bool(st.done() and st.result().current_state.id == GOAL_STATE.get(transition_id, -1))

    try:
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            executor.spin_once(timeout_sec=0.02)
            if stop():
                return
            if time.monotonic() > deadline:
                raise RltError(f'{target}: no lifecycle service /{target}/change_state within {timeout:.0f} s')
        sent = [send()]
        check_at = time.monotonic() + RESEND_AFTER
        probe: Any = None
        while True:
            executor.spin_once(timeout_sec=0.02)
            done = [f for f in sent if f.done()]
            if any(f.result().success for f in done):
                return
            if done:  # refused; a repeated request is refused once the first was served: ask the node
                if in_goal_state(RESEND_AFTER):
                    return
                raise RltError(f'{target}: {what} failed')
            if stop():
                return
            if time.monotonic() > deadline:
                raise RltError(f'{target}: lifecycle transition {transition_id} not answered within {timeout:.0f} s')
            if probe is None and time.monotonic() > check_at:
                probe = state_client.call_async(GetState.Request())
            elif probe is not None and probe.done():
                if probe.result().current_state.id == GOAL_STATE.get(transition_id, -1):
                    return  # served; its response was lost
                # the node answers but has not made the transition: the request was lost; send it again
                # (a node still busy with it answers no get_state until it is done)
                sent.append(send())
                probe, check_at = None, time.monotonic() + RESEND_AFTER
    finally:
        node.destroy_client(client)
        node.destroy_client(state_client)


def arm(node: Any, executor: Any, timeout: float, stop: Callable[[], bool] = lambda: False) -> bool:
    """Arm the actuator: the :data:`~rlt_bringup.topology.ARMING` transitions, in order (see :func:`transition`).

    Returns:
        True once armed; False when ``stop`` said to give up first.

    Raises:
        RltError: If a transition is refused (the hardware is not at rest...) or not answered.
    """
    for tr in ARMING:
        if stop():
            return False
        transition(node, executor, ACTUATOR.name, tr, timeout, stop)
    return not stop()


def ready_to_release(node: Any, states: Mapping[str, int], start: Any, record: bool) -> bool:
    """Stage 2 of the gate: every node (and, recorded, the recorder) says READY in ``states`` (``TestStatus``
    states by source), the numerical node's start service ``start`` is up, and the recorder has subscribed to
    every topic the nodes publish."""
    from rlt_msgs.msg import TestStatus
    ready = (*NODE_NAMES, *((RECORDER_NAME,) if record else ()))
    return (all(states.get(n, -1) >= TestStatus.STATE_READY for n in ready) and start.service_is_ready()
            and not (record and recorder_missing(node)))


def main(argv: list[str] | None = None) -> int:
    """``ros2 run rlt_bringup start_gate``: the gate of a graph started by ``ros2 launch``."""
    ap = argparse.ArgumentParser(prog='start_gate', description=__doc__.splitlines()[0])
    ap.add_argument('--no-record', action='store_true', help='no recorder in the graph: do not wait for it')
    ap.add_argument('--no-arm', action='store_true', help='do not arm the actuator (arm it by hand)')
    ap.add_argument('--timeout', type=float, default=120.0, help='for each stage (s)')
    ap.add_argument('--session', type=lambda s: int(s, 0), default=0, help="the run's session id (0: none)")
    ap.add_argument('--key-file', type=Path, default=None, help="the run key: statuses checked, start proved")
    args, ros_args = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    import rclpy
    from rclpy.experimental import EventsExecutor

    from rlt_common import qos, topics
    from rlt_common.errors import RltError
    from rlt_common.graphauth import GraphKey
    from rlt_common.ros import CommandClient, SessionFence
    from rlt_msgs.msg import RecordProgress, TestStatus
    try:
        key = GraphKey.from_file(args.key_file.expanduser()) if args.key_file is not None else None
    except RltError as exc:
        print(f'start_gate: error: {exc}', file=sys.stderr, flush=True)
        return 2
    rclpy.init(args=ros_args)
    node = rclpy.create_node('start_gate')
    executor = EventsExecutor()
    executor.add_node(node)
    states: dict[str, int] = {}

    def on_status(msg: Any) -> None:
        states[msg.source] = int(msg.state)
    fence = SessionFence(node, args.session, key)
    fence.subscription(TestStatus, topics.STATUS, on_status, qos.STATUS)
    recorded: set[str] = set()
    fence.subscription(RecordProgress, topics.RECORD_PROGRESS, lambda m: recorded.update(m.heard), qos.PROGRESS)
    record = not args.no_record

    def wait(what: str, done: Callable[[], bool]) -> None:
        deadline = time.monotonic() + args.timeout
        while not done():
            executor.spin_once(timeout_sec=0.02)
            if any(s == TestStatus.STATE_ABORTED for s in states.values()):
                raise RltError(f'a node aborted while waiting for {what}')
            if time.monotonic() > deadline:
                raise RltError(f'{what}: not within {args.timeout:.0f} s')

    try:
        if not args.no_arm:
            if record:
                wait('the recorder to record the actuator node', lambda: actuator_recorded(node, recorded))
            arm(node, executor, args.timeout)
        start = CommandClient(node, topics.START, key, args.session, 'start_gate')
        wait('every node READY and recorded', lambda: ready_to_release(node, states, start, record))
        fut, req = start.call_async()
        wait('the numerical node to accept the start', fut.done)
        if not start.trusted(req, fut.result()):
            raise RltError(f'the answer on {topics.START} did not come from the run\'s graph (run key)')
        if not fut.result().success:
            raise RltError(f'numerical_node refused the start: {fut.result().message}')
        print('start_gate: the test is released', file=sys.stderr, flush=True)
        return 0
    except RltError as exc:
        print(f'start_gate: error: {exc}', file=sys.stderr, flush=True)
        return 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
