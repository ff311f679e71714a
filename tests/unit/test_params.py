"""Typed, frozen parameters (issue 9): one dataclass per node, built once from its checked specs; modes as
enums; each dataclass agrees with its specs field by field."""

import dataclasses

import pytest

from rlt_actuator_sim.params import ActuatorParams, BridgeMode, HardwareKind
from rlt_common.errors import ConfigError
from rlt_common.modes import ClockMode, Method
from rlt_common.params import Params, ParamSpec, choices, spec_mismatches
from rlt_numerical.params import IntegratorKind, ModelKind, NumericalParams
from rlt_numerical.units import Units
from rlt_recorder.params import RecorderParams, Storage
from rlt_restart_module.judgment import ExhaustedPolicy
from rlt_restart_module.params import RestartParams

NODES = (RestartParams, ActuatorParams, NumericalParams, RecorderParams)


@pytest.mark.parametrize('cls', NODES, ids=lambda c: c.__name__)
def test_each_node_dataclass_is_its_specs_field_by_field(cls):
    assert spec_mismatches(cls) == []
    p = cls.defaults()
    assert [f.name for f in dataclasses.fields(p)] == [s.name for s in cls.SPECS]
    assert cls.from_values(p.as_dict()) == p
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.session = 5  # frozen: built once, at the edge


def test_modes_are_enums_and_numbers_keep_their_types():
    r = RestartParams.validated({'method': 'rtht', 'clock': 'realtime', 'exhausted_policy': 'accept',
                                 'max_attempts': 5.0}, 'case.yaml')
    assert r.method is Method.RTHT and r.clock is ClockMode.REALTIME and r.exhausted_policy is ExhaustedPolicy.ACCEPT
    assert r.max_attempts == 5 and type(r.max_attempts) is int  # YAML 5.0 for an integer, coerced once
    a = ActuatorParams.validated({'hardware': 'udp', 'bridge_mode': 'upload', 'sample_period': 1}, 'x')
    assert (a.hardware, a.bridge_mode, type(a.sample_period)) == (HardwareKind.UDP, BridgeMode.UPLOAD, float)
    n = NumericalParams.validated({'model': 'opensees', 'integrator': 'alpha_os', 'model_units': 'kip-in-s'}, 'x')
    assert (n.model, n.integrator, n.model_units) == (ModelKind.OPENSEES, IntegratorKind.ALPHA_OS, Units.KIP_IN_S)
    assert RecorderParams.defaults().storage is Storage.MCAP
    # The plain values go back to ROS as strings: the enum's value
    assert a.as_dict()['hardware'] == 'udp' and type(a.as_dict()['hardware']) is str
    assert r.replace(clock='accelerated').clock is ClockMode.ACCELERATED and r.clock is ClockMode.REALTIME


def test_bad_values_are_refused_with_the_specs_one_line_message():
    with pytest.raises(ConfigError, match=r"case\.yaml: clock: 'wall' is not one of accelerated, realtime"):
        RestartParams.validated({'clock': 'wall'}, 'case.yaml')
    with pytest.raises(ConfigError, match='stroke_limit: must be <= 10.0 m, got 11.0'):
        ActuatorParams.defaults().replace(stroke_limit=11.0)
    with pytest.raises(ConfigError, match='RestartParams: dt: missing'):
        RestartParams.from_values({k: v for k, v in RestartParams.defaults().as_dict().items() if k != 'dt'})


def test_a_dataclass_that_drifts_from_its_specs_is_caught():
    import enum

    class Shape(enum.StrEnum):
        ROUND = 'round'

    specs = (ParamSpec('radius', float, 1.0, 'r', 'm'), ParamSpec('shape', str, 'round', 's',
                                                                     choices=('round', 'square')),
             ParamSpec('count', int, 1, 'n'))

    @dataclasses.dataclass(frozen=True)
    class Drifted(Params):
        SPECS = specs
        radius: int
        shape: Shape
        extra: bool

    found = spec_mismatches(Drifted)
    assert any('fields' in m for m in found)                     # 'extra' is no spec, 'count' no field
    assert any('radius' in m and 'float' in m for m in found)    # int where the spec says float
    assert any('shape' in m and 'enum' in m for m in found)      # the enum lacks 'square'
    assert choices(Shape) == ('round',)
