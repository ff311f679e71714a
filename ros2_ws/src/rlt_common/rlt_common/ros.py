"""Thin rclpy glue shared by the nodes: typed parameter declaration, status, and the node main loop.

The rest of the glue lives beside it and is re-exported here, so ``from rlt_common.ros import ...`` keeps
working: :mod:`rlt_common.ledger` (publication counts, session fence) and :mod:`rlt_common.heartbeat`.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, cast

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.node import Node

from rlt_common.commands import CommandClient, command_service
from rlt_common.graphauth import GraphKey
from rlt_common.heartbeat import Heartbeats
from rlt_common.ledger import (
    CountedPublisher,
    PublicationLedger,
    SessionFence,
    run_key,
    sealed_publisher,
)
from rlt_common.params import ParamSpec, ParamValue, config_hash, run_configuration

__all__ = ['EXIT_SIGNALLED', 'SIGNAL_POLL', 'CommandClient', 'CountedPublisher', 'GraphNode', 'Heartbeats',
           'PublicationLedger', 'SessionFence', 'StatusReporter', 'declare_parameters', 'descriptor',
           'log_one_line_error', 'run_key', 'run_node', 'sealed_publisher', 'command_service']

_ROS_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
              float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_INT64_MAX = 2**63 - 1


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Build the ``ParameterDescriptor`` (type, description with unit, range, read-only) for ``spec``."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    choices = f' One of: {", ".join(spec.choices)}.' if spec.choices else ''
    d = ParameterDescriptor(
        name=spec.name, type=_ROS_TYPES[spec.type], description=spec.description + unit + choices,
        read_only=True, dynamic_typing=spec.type is float)
    if spec.type is float and (spec.minimum is not None or spec.maximum is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=float(spec.minimum if spec.minimum is not None else -sys.float_info.max),
            to_value=float(spec.maximum if spec.maximum is not None else sys.float_info.max), step=0.0)]
    elif spec.type is int and (spec.minimum is not None or spec.maximum is not None):
        d.integer_range = [IntegerRange(
            from_value=int(spec.minimum if spec.minimum is not None else -_INT64_MAX),
            to_value=int(spec.maximum if spec.maximum is not None else _INT64_MAX), step=0)]
    return d


def declare_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, ParamValue]:
    """Declare every spec on ``node`` and return the validated values.

    Floats are declared with dynamic typing so that a YAML ``1620000`` (an integer) is accepted for a
    double parameter; :meth:`ParamSpec.check` then coerces and range-checks every value.

    Raises:
        rlt_common.errors.ConfigError: naming the node and parameter, on a bad value.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    from rlt_common.errors import ConfigError
    out: dict[str, ParamValue] = {}
    for spec in specs:
        try:
            value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            given = getattr(node, '_parameter_overrides', {}).get(spec.name)
            if given is not None:
                spec.check(given.value, node.get_name())  # raises with the spec's own wording
            raise ConfigError(node.get_name(), spec.name, str(exc).splitlines()[0]) from exc
        out[spec.name] = spec.check(value, node.get_name())
    # what the node's statuses say it runs with (StatusReporter.config_hash): a multi-host runner checks it
    node.rlt_configuration = run_configuration(specs, out)  # type: ignore[attr-defined]
    return out



class StatusReporter:
    """Publishes ``rlt_msgs/TestStatus`` for one node on the shared status topic (latched QoS).

    Args:
        session: The run's session id; defaults to the ledger's.
        key: The run key its statuses are tagged with when it has no ledger (rlt's monitor); defaults to the
            ledger's.
    """

    def __init__(self, node: Node, method: str, clock: str, ledger: PublicationLedger | None = None,
                 session: int | None = None, key: GraphKey | None = None) -> None:
        from rlt_common import qos, topics
        from rlt_msgs.msg import TestStatus
        self._msg_type = TestStatus
        self._node = node
        self.session = int(session if session is not None else ledger.session if ledger is not None else 0)
        key = ledger.key if ledger is not None else key
        self._pub = (ledger.publisher(TestStatus, topics.STATUS, qos.STATUS) if ledger is not None
                     else sealed_publisher(node, TestStatus, topics.STATUS, qos.STATUS, key, self.session))
        self.method = method
        self.clock = clock
        self.state = TestStatus.STATE_STARTING
        configuration = getattr(node, 'rlt_configuration', None)
        self.config_hash = (config_hash(configuration, key.fingerprint if key is not None else '')
                            if configuration is not None else '')

    def publish(self, state: int, *, step: int = 0, total_steps: int = 0, cycle: int = 0, attempt: int = 0,
                samples: int = 0, test_time: float = 0.0, message: str = '') -> None:
        from rlt_common.convert import to_time
        msg = self._msg_type()
        msg.session = self.session
        msg.header.stamp = to_time(max(0.0, test_time))
        msg.source = self._node.get_name()
        msg.state = state
        msg.method = self.method
        msg.clock = self.clock
        msg.step, msg.total_steps, msg.cycle, msg.attempt = step, total_steps, cycle, attempt
        msg.samples = samples
        msg.test_time = test_time
        msg.message = message
        msg.config_hash = self.config_hash
        self.state = state
        self._pub.publish(msg)

    def wait_acked(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for every reader to acknowledge the statuses published so far."""
        from rclpy.duration import Duration
        return bool(self._pub.wait_for_all_acked(Duration(seconds=timeout)))


def log_one_line_error(name: str, exc: BaseException) -> None:
    """Print an error as one line on stderr (used before a node exists or after it is gone)."""
    print(f'[{name}] error: {exc}', file=sys.stderr, flush=True)


#: Exit code of a node stopped by a signal (after its controlled stop), as a shell reports SIGINT.
EXIT_SIGNALLED = 130
#: How long a node may take from the end of its test to its exit (s): the announcement of its counts (at most
#: 10 s), the node's destruction, the context's shutdown and the interpreter's. Past it, every thread's stack is
#: written to stderr and the process exits with code 1 (``faulthandler``, whose thread needs no GIL): an exit
#: that hangs in a C library no longer waits for the supervisor's SIGKILL, and says where it hung.
EXIT_WATCHDOG = 15.0
#: How often the main loop of a node looks at the signals received (s): the latency of a stop request.
SIGNAL_POLL = 0.05


class GraphNode(Protocol):
    """What :func:`run_node` needs of a node of the graph, beyond ``rclpy.node.Node`` (see there)."""

    done: Any  # rclpy.task.Future
    exit_code: int
    ledger: PublicationLedger

    @property
    def context(self) -> Any: ...
    def request_stop(self, reason: str) -> None: ...
    def exit_now(self, reason: str) -> None: ...
    def stop_timeout(self) -> float: ...
    def destroy_node(self) -> Any: ...
    def get_logger(self) -> Any: ...


def run_node(factory: Callable[[], GraphNode], name: str, args: list[str] | None = None) -> int:
    """The Jazzy ``main()`` of every node: init, spin until the node is done, always clean up.

    The node must expose ``done`` (a Future), ``exit_code``, ``ledger`` (:class:`PublicationLedger`) and
    the stop protocol: ``request_stop(reason)`` begins a controlled stop (the specimen returned to rest,
    that return published, the status ABORTED with ``reason``) that sets ``done`` within
    ``stop_timeout()`` seconds; ``exit_now(reason)`` tells the hardware to return to rest on its own and
    waits for nothing.

    Signals are the node's own (rclpy's handler is off, so the context stays up for the controlled stop):
    the first SIGINT/SIGTERM/SIGHUP requests the stop, a second changes nothing, a third or SIGUSR1 exits at
    once (:mod:`rlt_common.stopping`); a stopped node exits with code 130 once the stop is done, its counts
    announced and the node destroyed, and only then is the context shut down. The node also stops when the
    ``rlt`` that started it dies. A user error (:class:`RltError`) raised while the node is built is printed
    as one line and gives exit code 2.
    """
    import faulthandler

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from rlt_common.errors import RltError
    from rlt_common.stopping import StopSignals, watch_supervisor
    signals = StopSignals(prog=name).install()
    watch_supervisor()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor: Any = None  # rclpy.experimental.EventsExecutor (a factory function, not a type)
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(cast(Node, node))  # a GraphNode is an rclpy Node too
        stop_by: float | None = None
        while not node.done.done() and node.context.ok():
            if signals.exit_now:
                node.exit_now(f'{name} exited at once ({", ".join(signals.names)})')
                break
            if signals.requested and stop_by is None:
                node.request_stop(f'{name} stopped by {signals.first}')
                stop_by = time.monotonic() + node.stop_timeout()
            if stop_by is not None and time.monotonic() > stop_by:
                node.get_logger().error(f'the controlled stop did not end within {node.stop_timeout():.1f} s')
                node.exit_now(f'{name}: the controlled stop did not end in time')
                break
            executor.spin_until_future_complete(node.done, timeout_sec=SIGNAL_POLL)
        return EXIT_SIGNALLED if signals.requested else int(node.exit_code)
    except RltError as exc:
        log_one_line_error(name, exc)
        return 2
    finally:
        # Runs on to the interpreter's exit: cancelled only by the process's end.
        faulthandler.dump_traceback_later(EXIT_WATCHDOG, exit=True, file=sys.__stderr__ or sys.stderr)
        if node is not None:
            if not signals.exit_now and node.context.ok():
                # Let the recorder receive everything, then say what was published (it checks for loss).
                node.ledger.announce()
            if executor is not None:
                # Detached first: in Jazzy, destroying a node still added to an executor leaves the executor (the
                # EventsExecutor's timer thread among it) holding the node's entities while they are destroyed (a
                # hang seen in other projects; cascade_lifecycle#14 removes the node first for this). Not
                # reproduced here: the exit watchdog stays as the last guard.
                executor.remove_node(cast(Node, node))
                executor.shutdown(timeout_sec=1.0)  # no callback runs while the node is destroyed
            node.destroy_node()
        rclpy.try_shutdown()


def endpoints_matched(node: Any, peer: str, publisher: Any, subscription: Any) -> bool:
    """Node ``peer``'s reader of ``publisher``'s topic and its writer of ``subscription``'s are matched with these.

    That some reader has matched is not enough: the recorder's, the monitor's or a stranger's may match first,
    and a stream started then is lost to a peer matched later (the restart node's actuator saw "setpoint stream
    gap: expected sample 0, got 23" beside a CPU hog). An endpoint is in the graph no later than it is matched,
    so: the peer's endpoints are in the graph, and these are matched with at least as many as the graph shows.
    """
    readers = node.get_subscriptions_info_by_topic(publisher.topic_name)
    writers = node.get_publishers_info_by_topic(subscription.topic_name)
    if not (any(e.node_name == peer for e in readers) and any(e.node_name == peer for e in writers)):
        return False
    return bool(publisher.get_subscription_count() >= len(readers) and
                subscription.get_publisher_count() >= len(writers))
