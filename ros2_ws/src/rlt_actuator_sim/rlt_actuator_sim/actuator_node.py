"""``actuator_node``: the actuator and specimen side as a ROS 2 lifecycle node.

It keeps the lifecycle, the topics and one driver (:mod:`rlt_actuator_sim.driver`) over the hardware interface
that ``hardware`` chooses (:mod:`rlt_actuator_sim.backends`). The driver plays ``rlt/setpoints``, checks every
block and measurement against the interlocks and answers on ``rlt/measurements``; in real time its timing, buffer
and link go to ``/diagnostics`` (real-time clock only). ``configure`` builds the hardware; ``activate`` arms it (at
rest at its initial state, or refused) and only then subscribes to the setpoints. A violation, a lost heartbeat,
an ABORTED status or a stop makes a **controlled abort**: the command returns to the initial state within
``abort_velocity``/``abort_acceleration``, that return is published on ``rlt/abort_setpoints`` and
``rlt/abort_measurements``, and the status says ABORTED with the reason (exit code 1).
"""

from __future__ import annotations

from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.task import Future

from rlt_actuator_sim.backends import create_hardware
from rlt_actuator_sim.driver import Driver
from rlt_actuator_sim.drivers import make_driver
from rlt_actuator_sim.hardware import HardwareInterface
from rlt_actuator_sim.outputs import ActuatorOutputs
from rlt_actuator_sim.params import PARAMETERS, ActuatorParams, HardwareKind, check_abort_bounds
from rlt_common import qos, topics
from rlt_common.convert import setpoints_from_msg
from rlt_common.errors import ProtocolError, RltError
from rlt_common.modes import ClockMode
from rlt_common.ros import Heartbeats, PublicationLedger, StatusReporter, declare_parameters, run_key, run_node
from rlt_common.stopping import ABORTING
from rlt_msgs.msg import SetpointBlock, TestStatus

NODE_NAME = 'actuator_node'
#: ABORTED sources that stop an accelerated test too (in real time all do); the record never goes unrecorded.
_FOLLOWED_WHEN_ACCELERATED = ('restart_node', 'rlt_monitor', 'recorder_node')
_REFUSING = ('restart_node', 'rlt_monitor')  # their ABORTED ends a node never armed (a refused start), as numerical's


class ActuatorNode(LifecycleNode):
    """Actuator/damper node over one :class:`~rlt_actuator_sim.hardware.HardwareInterface` and one driver."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = p = ActuatorParams.from_values(declare_parameters(self, PARAMETERS))
        check_abort_bounds(p, NODE_NAME)
        self.realtime = p.clock is ClockMode.REALTIME
        self.Ts = p.sample_period
        self.hardware: HardwareInterface | None = None  # from configure to cleanup
        self.driver: Driver | None = None  # once armed
        self.armed = False
        self.done: Future = Future()
        self.exit_code = 0
        self._stopping = ''
        self._exiting_now = False
        self._stream_abort = ''  # the restart node's cause, once its controlled stop has begun
        self.ledger = PublicationLedger(self, p.session, p.recorded, run_key(self, p.key_file))
        self.status = StatusReporter(self, '', p.clock, self.ledger)
        self.out = ActuatorOutputs(self, self.ledger, p.clock, p.session, self.Ts, p.hardware is HardwareKind.UDP)
        self.sub_sp: Any = None
        self.sub_status = self.ledger.subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        self.heartbeats = Heartbeats(self, lambda: self.status.state, ('restart_node',), p.heartbeat_period,
                                     p.heartbeat_timeout, self._on_peer_lost, fence=self.ledger.fence)
        self._armed_timers: list[Any] = []  # rclpy Timers while armed
        self.status.publish(TestStatus.STATE_STARTING, message='unconfigured: configure, then activate to arm')

    @property
    def hw(self) -> HardwareInterface:
        """The hardware, from configure to cleanup."""
        if self.hardware is None:
            raise ProtocolError(f'{NODE_NAME}: no hardware: the node is not configured')
        return self.hardware

    def _live(self) -> Driver | None:
        """The driver while armed and the test is not over, else None."""
        return self.driver if self.armed and not self.done.done() else None

    # -- lifecycle ----------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        p = self.p
        try:
            self.hardware = create_hardware(p)
            p.safety_limits()  # refused here, before anything is armed
        except RltError as exc:
            self._refuse(str(exc))
            return TransitionCallbackReturn.FAILURE
        self.status.publish(TestStatus.STATE_STARTING, message=f'configured ({p.hardware} hardware): activate to arm')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        p, hw = self.p, self.hw
        try:
            hw.activate()  # at rest at the initial state, or refused
            self.driver = make_driver(hw, p, self.out.emit, lambda: self._stream_abort)
        except RltError as exc:
            hw.deactivate()  # nothing was armed: a bridge closes its socket
            self._refuse(f'cannot arm: {exc}')
            return TransitionCallbackReturn.FAILURE
        self.armed = True
        self.driver.begin()
        self._armed_timers += [self.create_timer(0.05, self._service), self.create_timer(
            p.diagnostics_period, lambda: self.out.diagnose(self.driver, self.hardware))]
        self._armed_timers += [self.create_timer(0.02, self._check_outcome)] if self.realtime else []
        # Only this session's blocks are ever played: another run's (or a stale one's) are dropped unread.
        self.sub_sp = self.ledger.subscription(SetpointBlock, topics.SETPOINTS, self._on_setpoints, qos.stream(p.clock))
        self.status.publish(TestStatus.STATE_READY, message=f'armed: {p.hardware} hardware active, at rest at '
                                                            f'{hw.initial_position:.6g} m')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._disarm('deactivated')

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.hardware = self.driver = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._disarm('shut down')

    def _refuse(self, message: str) -> None:
        """A configuration or arming error: one line, ABORTED, heartbeats stopped, exit code 2; nothing moved."""
        self.get_logger().error(message)
        self.status.publish(TestStatus.STATE_ABORTED, message=message)
        self.heartbeats.stop()  # the last one says ABORTED; no thread of this node publishes while it ends
        self.exit_code = 2
        if not self.done.done():
            self.done.set_result(False)

    def _disarm(self, why: str) -> TransitionCallbackReturn:
        """Bring a test still under way to rest (controlled abort), then disarm the hardware."""
        if not self.armed or self.driver is None:
            return TransitionCallbackReturn.SUCCESS
        if not self.done.done():
            self.driver.abort(f'actuator_node {why}')
        self.driver.wait(self.p.stop_time + 2.0)
        if self.context.ok() or not self.realtime:
            self._check_outcome()  # the executor may not spin again: say how it ended now
        if self.sub_sp is not None:
            self.destroy_subscription(self.sub_sp)
            self.sub_sp = None
        for timer in self._armed_timers:
            self.destroy_timer(timer)
        self._armed_timers.clear()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        if self.armed and self.hardware is not None:
            self.armed = False
            self.hw.deactivate()

    # -- the stream ---------------------------------------------------------------------------------
    def _on_setpoints(self, msg: SetpointBlock) -> None:
        if (d := self._live()) is not None:
            d.push(setpoints_from_msg(msg))
            self._check_outcome()

    def _on_status(self, msg: TestStatus) -> None:
        if msg.source == 'restart_node' and msg.message.startswith(ABORTING):
            self._stream_abort = msg.message[len(ABORTING):]
        if msg.state != TestStatus.STATE_ABORTED or msg.source == self.get_name():
            return
        if (d := self._live()) is not None and (self.realtime or msg.source in _FOLLOWED_WHEN_ACCELERATED):
            d.abort(f'{msg.source} aborted: {msg.message}')  # nothing buffered is played
            self._check_outcome()
        elif not self.armed and self.status.state < TestStatus.STATE_FINISHED and msg.source in _REFUSING:
            self._finish(False, f'{msg.source} aborted before it was armed: {msg.message} (nothing moved)')

    def _on_peer_lost(self, peer: str, silence: float) -> None:
        if (d := self._live()) is not None:
            d.abort(self.heartbeats.lost_text(peer, silence))
            self._check_outcome()

    def _service(self) -> None:
        if (d := self._live()) is not None and self.hardware is not None:
            d.service()
            self._check_outcome()

    def _check_outcome(self) -> None:
        """Once the driver says how its part ended: the last diagnostics, the abort record, the status."""
        d = self.driver
        if d is None or d.outcome is None or self.done.done():
            return
        self.out.diagnose(d, self.hardware)
        if d.abort_block is not None and self.context.ok():
            self.out.record_abort(d.abort_block)
        self._finish(*d.outcome)

    def request_stop(self, reason: str) -> None:
        """Controlled stop (a signal, the supervisor's death): a controlled abort with ``reason``, then the node
        ends whatever ``exit_on_finish`` says. Unarmed, nothing has moved: it only says so."""
        self._stopping = reason
        if self.done.done():
            return
        if self.status.state >= TestStatus.STATE_FINISHED:
            self.done.set_result(False)  # the test had ended (exit_on_finish false): just exit
        elif not self.armed or self.driver is None:
            self._finish(False, f'{reason} before it was armed; nothing moved')
        else:
            self.driver.abort(reason)
            self._check_outcome()

    def stop_timeout(self) -> float:
        """Upper bound of :meth:`request_stop` (s): the return from anywhere in the stroke, and a margin."""
        return self.p.stop_time + 5.0

    def exit_now(self, reason: str) -> None:
        """Exit without waiting: the hardware is told to return to rest on its own."""
        self._stopping = self._stopping or reason
        self._exiting_now = True
        if self.driver is not None:
            self.driver.abort(reason)
            self.driver.stop_now()
        if self.hardware is not None and self.armed:
            self.hw.abort()

    def destroy_node(self) -> None:
        """A test still running is first returned to the initial state, unless the node exits at once."""
        if self.armed and not self.done.done() and not self._exiting_now:
            self._disarm('stopped (interrupted)')
        self._release()
        self.heartbeats.stop()
        super().destroy_node()

    def _finish(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        self._release()
        self.status.publish(TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED,
                            samples=self.hardware.samples_played if self.hardware is not None else 0, message=message)
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        self.heartbeats.stop()  # the last one says how it ended
        if self.p.exit_on_finish or not ok or self._stopping:
            self.done.set_result(ok)


def arm(node: ActuatorNode) -> bool:
    """Configure and activate ``node`` in-process (what ``rlt run`` does over the lifecycle services)."""
    return (node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            and node.trigger_activate() == TransitionCallbackReturn.SUCCESS)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_actuator_sim actuator_node``."""
    return run_node(ActuatorNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
