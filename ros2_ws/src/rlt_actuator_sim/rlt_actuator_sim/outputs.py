"""What the actuator node publishes besides its status: the measurements, the record of a return to rest after an
abort, and (real time) its driver's ``/diagnostics``."""

from __future__ import annotations

from lifecycle_msgs.msg import TransitionEvent
from rclpy.node import Node

from rlt_actuator_sim.driver import OK, WARN, Driver
from rlt_actuator_sim.link_account import BridgeStats
from rlt_common import qos, topics
from rlt_common.convert import measurements_to_msg, setpoints_to_msg
from rlt_common.diagnostics import DiagnosticsPublisher
from rlt_common.modes import ClockMode
from rlt_common.ros import PublicationLedger
from rlt_common.stream import Measurements
from rlt_msgs.msg import MeasurementBlock, SetpointBlock


class ActuatorOutputs:
    """The actuator node's publishers (all through its ledger, so every message is counted for the record).

    Args:
        node: The actuator node.
        ledger: Its publication ledger.
        clock: The clock mode (the stream's QoS; the playback's ``/diagnostics`` exist in real time only).
        session: The run's session id.
        sample_period: Ts (s): a block is stamped with its first sample's test time.
        link: The hardware is a controller link: its statistics go to ``/diagnostics`` in either clock.
    """

    def __init__(self, node: Node, ledger: PublicationLedger, clock: ClockMode, session: int,
                 sample_period: float, link: bool = False) -> None:
        self.Ts = sample_period
        self.session = session
        self.measurements = ledger.publisher(MeasurementBlock, topics.MEASUREMENTS, qos.stream(clock))
        self.abort_setpoints = ledger.publisher(SetpointBlock, topics.ABORT_SETPOINTS, qos.RECORD)
        self.abort_measurements = ledger.publisher(MeasurementBlock, topics.ABORT_MEASUREMENTS, qos.RECORD)
        self.realtime = clock is ClockMode.REALTIME
        self.link = link
        self.diag = DiagnosticsPublisher(node, ledger) if self.realtime or link else None
        self._msg = MeasurementBlock(session=session)  # filled in place: one driver emits, from one thread
        # rcl_lifecycle publishes the node's transition events: announced with its counts, a bag that misses the
        # arming says so in its loss account
        self.transitions = ledger.count_heard(TransitionEvent, '~/transition_event')

    def emit(self, m: Measurements) -> None:
        """One block's measurements on ``rlt/measurements``."""
        self.measurements.publish(measurements_to_msg(m, m.setpoints.sample_index * self.Ts, self._msg))

    def record_abort(self, m: Measurements) -> None:
        """The return to rest after an abort: its commands and what was measured."""
        self.abort_setpoints.publish(setpoints_to_msg(m.setpoints, self.Ts, session=self.session))
        self.abort_measurements.publish(measurements_to_msg(m, m.setpoints.sample_index * self.Ts,
                                                            session=self.session))

    def diagnose(self, driver: Driver | None, hardware: object) -> None:
        """The driver's status on ``/diagnostics`` (real time) and the controller link's statistics."""
        got = driver.diagnostics() if driver is not None else None
        link: BridgeStats | None = getattr(hardware, 'stats', None)
        if got is not None and self.diag is not None:
            self.diag.publish('playback', *got)
        if link is not None and self.diag is not None and self.link:
            bad = link.refused_total or link.timing_suspect
            self.diag.publish('controller link', WARN if bad else OK,
                              f'protocol version {link.version}: {link.received} datagrams accepted, '
                              f'{link.refused_total} refused {link.refused or ""}, {link.timing_suspect} of '
                              f'{link.timing_windows} timing windows suspect', link.flat())
