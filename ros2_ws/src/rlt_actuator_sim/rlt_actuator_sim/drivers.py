"""The choice of driver: from the clock mode, and whose clock the hardware plays on
(:class:`~rlt_actuator_sim.hardware.HardwareClock`)."""

from __future__ import annotations

from collections.abc import Callable

from rlt_actuator_sim.block_driver import BlockDriver
from rlt_actuator_sim.clocked_driver import ClockedDriver
from rlt_actuator_sim.driver import Driver, Emit
from rlt_actuator_sim.forward_driver import ForwardDriver
from rlt_actuator_sim.hardware import HardwareInterface, QueuedHardware, TickedHardware
from rlt_actuator_sim.params import ActuatorParams
from rlt_common.errors import ProtocolError
from rlt_common.modes import ClockMode
from rlt_common.safety import LimitChecker, ReturnToRest


def make_driver(hw: HardwareInterface, p: ActuatorParams, emit: Emit, cause: Callable[[], str]) -> Driver:
    """The driver for an active ``hw``, with the interlocks and the return to rest from ``p`` (arguments:
    :class:`~rlt_actuator_sim.driver.Driver`). Accelerated: :class:`BlockDriver`. Real time: :class:`ForwardDriver`
    for a hardware with a clock of its own, :class:`ClockedDriver` for one that plays ticks of the host's.

    Raises:
        RltError: If the limits are inconsistent, or a real-time test runs on a hardware that can do neither.
    """
    limits = LimitChecker(p.safety_limits(), hw.initial_position)
    rest = ReturnToRest(hw.initial_position, p.abort_velocity, p.abort_acceleration, p.sample_period)
    if p.clock is not ClockMode.REALTIME:
        return BlockDriver(hw, limits, rest, p, emit, cause)
    if isinstance(hw, QueuedHardware):
        return ForwardDriver(hw, limits, rest, p, emit, cause)
    if isinstance(hw, TickedHardware):
        return ClockedDriver(hw, limits, rest, p, emit, cause)
    raise ProtocolError(f'{type(hw).__name__} plays neither ticks of the host clock nor on a clock of its own: '
                        'it cannot run a real-time test')
