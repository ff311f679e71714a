"""The hardware backends of the actuator node, by the ``hardware`` parameter: the simulated actuator and
damper (:mod:`rlt_actuator_sim.simulated`) and the UDP bridge to a real-time controller
(:mod:`rlt_actuator_sim.udp_bridge`).

This module sits above both, so neither imports the other; a bridge to another controller adds its factory
to :data:`BACKENDS` and nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from rlt_actuator_sim.actuator import SecondOrderActuator
from rlt_actuator_sim.hardware import HardwareInterface
from rlt_actuator_sim.link_account import LinkOptions
from rlt_actuator_sim.linkauth import LinkKey, read_key_file
from rlt_actuator_sim.params import ActuatorParams, HardwareKind, SpecimenKind
from rlt_actuator_sim.simulated import SimulatedHardware
from rlt_actuator_sim.specimen import BoucWenSpecimen, MaxwellDamper, Specimen, ViscousDamper
from rlt_actuator_sim.udp_bridge import UdpStreamHardware, UdpUploadHardware, open_bridge

HardwareFactory = Callable[[ActuatorParams], HardwareInterface]


def simulated_from_params(p: ActuatorParams) -> SimulatedHardware:
    """The simulated backend from the actuator node's parameters (the controller emulator runs it too)."""
    actuator = SecondOrderActuator(p.natural_frequency, p.damping_ratio, p.sample_period)
    return SimulatedHardware(actuator, specimen_from_params(p), p.stroke_limit, p.displacement_noise, p.force_noise,
                             p.noise_seed)


def specimen_from_params(p: ActuatorParams) -> Specimen:
    """The simulated specimen ``p.specimen`` names (the controller emulator plays it too)."""
    if p.specimen is SpecimenKind.MAXWELL:
        return MaxwellDamper(p.damper_coefficient, p.damper_exponent, p.relaxation_time, p.sample_period)
    if p.specimen is SpecimenKind.BOUC_WEN:
        return BoucWenSpecimen(p.bouc_wen_stiffness, p.bouc_wen_post_yield_ratio, p.bouc_wen_A, p.bouc_wen_beta,
                               p.bouc_wen_gamma, p.bouc_wen_n, p.sample_period)
    return ViscousDamper(p.damper_coefficient, p.damper_exponent)


def udp_from_params(p: ActuatorParams) -> UdpStreamHardware | UdpUploadHardware:
    """The UDP bridge from the actuator node's parameters.

    Raises:
        ConfigError: A key file that cannot be used (naming it), or version 1 to a remote controller unasked.
    """
    key = LinkKey(read_key_file(Path(p.controller_key_file).expanduser())) if p.controller_key_file else None
    options = LinkOptions(key=key, allow_v1=p.controller_allow_v1, initial_position=p.initial_position,
                          refusal_limit=p.controller_refusal_limit, timing_check=p.controller_timing_check)
    return open_bridge(p.controller_host, p.controller_port, p.bridge_mode.value, p.sample_period, p.stroke_limit,
                       p.bridge_timeout, p.bridge_retries, p.controller_heartbeat_period,
                       p.controller_heartbeat_timeout, p.max_datagram, options=options)


#: Hardware backends by the value of the ``hardware`` parameter.
BACKENDS: dict[HardwareKind, HardwareFactory] = {HardwareKind.SIMULATED: simulated_from_params,
                                                 HardwareKind.UDP: udp_from_params}


def create_hardware(p: ActuatorParams) -> HardwareInterface:
    """Build the backend ``p.hardware`` names from the actuator node's parameters."""
    return BACKENDS[p.hardware](p)
