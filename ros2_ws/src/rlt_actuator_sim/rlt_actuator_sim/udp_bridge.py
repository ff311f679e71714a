"""The UDP bridge backend of the hardware interface: setpoints to an external real-time controller.

``hardware: udp`` makes the actuator node send its setpoints to a controller that speaks the protocol of
:mod:`rlt_actuator_sim.protocol` (``docs/controller_protocol.md``), and return the controller's measured
displacement, velocity and force. Two ways to load (``bridge_mode``), one backend each over one session
(:class:`~rlt_actuator_sim.udp_link.UdpLink`):

* ``stream`` (:class:`~rlt_actuator_sim.udp_stream.UdpStreamHardware`, the host's clock): commands are sent as
  they are to be played, and the controller plays each on arrival;
* ``upload`` (:class:`~rlt_actuator_sim.udp_upload.UdpUploadHardware`, the controller's clock): each block is a
  trajectory, uploaded, acknowledged complete, started and played on the controller's clock.

Every exchange is keyed by the sample index, so a lost, duplicated or reordered datagram in either direction is
recovered by resending. Feedback is checked sample by sample (duplicates and samples outside the block are
counted and ignored; reordering and gaps in the controller's sequence numbers are counted).

Safety: a block is refused before it leaves (non-finite, beyond the stroke); the controller's silence for
``heartbeat_timeout``, an answer that never comes after ``max_retries`` resends, or a controller that reports an
abort raises :class:`~rlt_common.errors.SafetyError`. The bridge sends a heartbeat every ``heartbeat_period`` when
it has nothing else to send, and the controller returns to rest on its own when the bridge goes silent.
"""

from __future__ import annotations

from rlt_actuator_sim import protocol as pr
from rlt_actuator_sim.channel import Faults
from rlt_actuator_sim.link_account import BridgeStats, LinkOptions
from rlt_actuator_sim.udp_stream import UdpStreamHardware
from rlt_actuator_sim.udp_upload import UdpUploadHardware
from rlt_common.errors import ProtocolError

__all__ = ['BridgeStats', 'LinkOptions', 'UdpStreamHardware', 'UdpUploadHardware', 'open_bridge']


def open_bridge(host: str, port: int, mode: str, sample_period: float, stroke_limit: float, timeout: float = 0.02,
                max_retries: int = 50, heartbeat_period: float = 0.1, heartbeat_timeout: float = 1.0,
                max_datagram: int = pr.DEFAULT_MAX_DATAGRAM, faults: Faults | None = None,
                bind_host: str = '0.0.0.0',
                options: LinkOptions | None = None) -> UdpStreamHardware | UdpUploadHardware:
    """The bridge backend for ``mode`` (``'stream'`` or ``'upload'``); the other arguments are
    :class:`~rlt_actuator_sim.udp_link.UdpLink`'s.

    Raises:
        ProtocolError: If ``mode`` is neither.
    """
    if mode not in ('stream', 'upload'):
        raise ProtocolError(f'bridge_mode {mode!r} is not stream or upload')
    cls = UdpStreamHardware if mode == 'stream' else UdpUploadHardware
    return cls(host, port, sample_period, stroke_limit, timeout, max_retries, heartbeat_period, heartbeat_timeout,
               max_datagram, faults, bind_host, options)
