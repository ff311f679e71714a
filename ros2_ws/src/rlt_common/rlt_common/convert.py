"""Conversions between the plain stream data of :mod:`rlt_common.stream` and ``rlt_msgs`` messages.

Arrays cross as ``array.array('d')`` built from raw bytes: the generated setters accept it without a
per-element Python check, and received sequences are viewed as numpy arrays without copying.
"""

from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Time

from rlt_common.stream import Measurements, Phase, Setpoints
from rlt_msgs.msg import MeasurementBlock, SetpointBlock


def to_time(seconds: float) -> Time:
    """A ``builtin_interfaces/Time`` for a non-negative number of seconds."""
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(t: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return float(t.sec + t.nanosec * 1e-9)


def _arr(values: np.ndarray) -> array.array[float]:
    a = array.array('d')
    a.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return a


def _np(seq: array.array[float]) -> np.ndarray:
    return np.frombuffer(seq, dtype=np.float64) if len(seq) else np.empty(0)


def _stamp(msg: SetpointBlock | MeasurementBlock, seconds: float) -> None:
    ns = int(round(seconds * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def setpoints_to_msg(sp: Setpoints, sample_period: float, msg: SetpointBlock | None = None,
                     session: int | None = None) -> SetpointBlock:
    """Message for a block of setpoints, stamped with the test time of its first sample.

    Args:
        msg: A message to fill in place (the real-time stream reuses one; publishing serialises it at once).
        session: The run's session id (``None``: the one ``msg`` carries, or 0 for a new message).
    """
    msg = SetpointBlock() if msg is None else msg
    if session is not None:
        msg.session = session
    _stamp(msg, sp.sample_index * sample_period)
    msg.cycle, msg.attempt, msg.phase = sp.cycle, sp.attempt, int(sp.phase)
    msg.sample_index, msg.cycle_sample, msg.sample_count = sp.sample_index, sp.cycle_sample, sp.count
    msg.held, msg.end_of_cycle, msg.end_of_test = sp.held, sp.end_of_cycle, sp.end_of_test
    msg.aborted = sp.aborted
    msg.sample_period = sample_period
    msg.command = _arr(sp.command)
    return msg


def setpoints_from_msg(msg: SetpointBlock) -> Setpoints:
    """Plain setpoints from a message (the command array is a read-only view of the message)."""
    return Setpoints(cycle=msg.cycle, attempt=msg.attempt, phase=Phase(msg.phase), sample_index=msg.sample_index,
                     cycle_sample=msg.cycle_sample, count=msg.sample_count, held=msg.held,
                     end_of_cycle=msg.end_of_cycle, end_of_test=msg.end_of_test, command=_np(msg.command),
                     aborted=msg.aborted)


def measurements_to_msg(m: Measurements, stamp: Time | float, msg: MeasurementBlock | None = None,
                        session: int | None = None) -> MeasurementBlock:
    """Message for a block of measurements, with the setpoints' indexing.

    Args:
        stamp: The stamp, or test time (s).
        msg: A message to fill in place (the real-time playback reuses one).
        session: The run's session id (``None``: the one ``msg`` carries, or 0 for a new message).
    """
    sp = m.setpoints
    msg = MeasurementBlock() if msg is None else msg
    if session is not None:
        msg.session = session
    if isinstance(stamp, Time):
        msg.header.stamp = stamp
    else:
        _stamp(msg, stamp)
    msg.cycle, msg.attempt, msg.phase = sp.cycle, sp.attempt, int(sp.phase)
    msg.sample_index, msg.cycle_sample, msg.sample_count = sp.sample_index, sp.cycle_sample, sp.count
    msg.held, msg.end_of_cycle, msg.end_of_test = sp.held, sp.end_of_cycle, sp.end_of_test
    msg.aborted = sp.aborted
    msg.underruns = m.underruns
    msg.displacement = _arr(m.displacement)
    msg.velocity = _arr(m.velocity)
    msg.force = _arr(m.force)
    return msg


def measurements_from_msg(msg: MeasurementBlock, command: np.ndarray | None = None) -> Measurements:
    """Plain measurements from a message; ``command`` (if known) is attached to the rebuilt setpoints."""
    cmd = command if command is not None else np.full(len(msg.force), math.nan)
    sp = Setpoints(cycle=msg.cycle, attempt=msg.attempt, phase=Phase(msg.phase), sample_index=msg.sample_index,
                   cycle_sample=msg.cycle_sample, count=msg.sample_count, held=msg.held, end_of_cycle=msg.end_of_cycle,
                   end_of_test=msg.end_of_test, command=cmd, aborted=msg.aborted)
    return Measurements(setpoints=sp, displacement=_np(msg.displacement), velocity=_np(msg.velocity),
                        force=_np(msg.force), underruns=int(msg.underruns))
