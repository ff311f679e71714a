"""``actuator_node``: the actuator and specimen side as a ROS 2 node.

Plays each block from ``rlt/setpoints`` on the hardware interface chosen by the ``hardware`` parameter
and answers it on ``rlt/measurements`` (measured displacement, velocity and force per sample). A command
the hardware refuses (not finite, beyond the stroke, out of sequence) stops the node with the specimen
held where it is, and an ABORTED status naming the problem.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.task import Future
from rlt_msgs.msg import MeasurementBlock, SetpointBlock, TestStatus

from rlt_actuator_sim.hardware import create_hardware
from rlt_actuator_sim.params import PARAMETERS
from rlt_common import qos, topics
from rlt_common.convert import measurements_to_msg, setpoints_from_msg
from rlt_common.errors import RltError
from rlt_common.ros import PublicationLedger, StatusReporter, declare_parameters, run_node

NODE_NAME = 'actuator_node'


class ActuatorNode(Node):
    """Actuator/damper node over one :class:`~rlt_actuator_sim.hardware.HardwareInterface`."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMETERS)
        self.hw = create_hardware(self.p)
        self.done: Future = Future()
        self.exit_code = 0
        self.ledger = PublicationLedger(self)
        self.status = StatusReporter(self, '', '', self.ledger)
        self.pub_meas = self.ledger.publisher(MeasurementBlock, topics.MEASUREMENTS, qos.stream(self.p['clock']))
        self.sub_sp = self.create_subscription(SetpointBlock, topics.SETPOINTS, self._on_setpoints,
                                               qos.stream(self.p['clock']))
        self.sub_status = self.create_subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        self.hw.activate()
        self.status.publish(TestStatus.STATE_READY, message=f'{self.p["hardware"]} hardware active, at rest')

    def _on_setpoints(self, msg: SetpointBlock) -> None:
        if self.done.done():
            return
        try:
            m = self.hw.apply(setpoints_from_msg(msg))
        except RltError as exc:
            self._finish(False, str(exc))
            return
        self.pub_meas.publish(measurements_to_msg(m, msg.header.stamp))
        if msg.end_of_test:
            self._finish(True, f'end of test after {self.hw.samples_played} samples; specimen at rest')

    def _on_status(self, msg: TestStatus) -> None:
        # The restart node ended without an end-of-test block (e.g. it lost a peer): stop too.
        if msg.source == 'restart_node' and msg.state == TestStatus.STATE_ABORTED and not self.done.done():
            self._finish(False, f'restart_node aborted: {msg.message}')

    def _finish(self, ok: bool, message: str) -> None:
        self.hw.deactivate()
        self.status.publish(TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED,
                            samples=self.hw.samples_played, message=message)
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        if self.p['exit_on_finish'] or not ok:
            self.done.set_result(ok)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_actuator_sim actuator_node``."""
    return run_node(ActuatorNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
