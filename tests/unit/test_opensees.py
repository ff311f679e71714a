"""The OpenSeesPy backend: the hybrid coupling against the project's own integrators, the shipped example
models, the stability check and the model-file errors."""

import math
from pathlib import Path

import numpy as np
import pytest

from rlt_common.errors import ConfigError
from rlt_common.params import defaults
from rlt_numerical.integrators import AlphaOS
from rlt_numerical.params import PARAMETERS, NumericalParams
from rlt_numerical.structure import CentralDifference, SdofFrame
from rlt_numerical.substructure import make_integrator, sdof_model

SRC = Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src'

# No skip: scripts/setup.sh installs OpenSeesPy and CI must run these (an import failure fails the suite).
from rlt_numerical.opensees_model import OpenSeesIntegrator, import_opensees  # noqa: E402


def test_opensees_imports_with_its_libraries():
    ops = import_opensees()
    assert callable(ops.analyze) and ops.version()

MODELS = SRC / 'rlt_numerical' / 'models'
FRAME = SdofFrame(1.62e6, 2.879e5, 3.2e7)


def damper(v: float) -> float:
    return 4000.0 * math.copysign(abs(v) ** 0.5, v)


def record(n: int) -> np.ndarray:
    t = np.arange(n) * 0.01
    return 0.3 * (np.sin(2.1 * t) + 0.5 * np.sin(9.0 * t)) * np.minimum(t / 0.5, 1.0)  # ag_0 = 0: at rest


def hybrid(integ) -> tuple[np.ndarray, np.ndarray]:
    """Targets d_1..d_N and forces R_1..R_N with the damper model at the integrator's target velocity."""
    d, r = [integ.start()], []
    for i in range(1, integ.total_steps + 1):
        r.append(damper(integ.target_velocity))
        if i < integ.total_steps:
            d.append(integ.step(r[-1]))
        else:
            integ.finish(r[-1])
    return np.array(d), np.array(r)


def test_opensees_central_difference_equals_the_sdof_integrator_to_rounding():
    ag = record(1500)
    os_d, os_r = hybrid(OpenSeesIntegrator(MODELS / 'sdof_frame.py', 'central_difference', 0.01, ag))
    cd = CentralDifference(FRAME, 0.01, ag)
    d, r = [cd.start()], []
    for i in range(1, 1501):
        r.append(damper((cd.displacement - (d[-2] if len(d) > 1 else 0.0)) / 0.01))
        if i < 1500:
            d.append(cd.step(r[-1]))
    scale = np.max(np.abs(d))
    assert scale > 1e-3
    assert np.max(np.abs(os_d - np.array(d))) < 1e-12 * scale
    assert np.max(np.abs(os_r - np.array(r))) < 1e-9 * np.max(np.abs(r))


@pytest.mark.parametrize('alpha', [0.0, -0.1, -1.0 / 3.0])
def test_opensees_alpha_os_equals_our_alpha_os_to_rounding(alpha):
    ag = record(1500)
    os_d, os_r = hybrid(OpenSeesIntegrator(MODELS / 'sdof_frame.py', 'alpha_os', 0.01, ag, alpha=alpha))
    my_d, my_r = hybrid(AlphaOS(sdof_model(FRAME), 0.01, ag, alpha=alpha))
    assert np.max(np.abs(os_d - my_d)) < 1e-12 * np.max(np.abs(my_d))
    assert np.max(np.abs(os_r - my_r)) < 1e-9 * np.max(np.abs(my_r))


def test_paper_frame_2d_has_the_papers_first_mode_and_response():
    ag = record(1500)
    integ = OpenSeesIntegrator(MODELS / 'paper_frame_2d.py', 'alpha_os', 0.01, ag, alpha=0.0)
    assert integ.modes(1)[0] == pytest.approx(FRAME.omega, rel=1e-6)
    frame_d, frame_r = hybrid(integ)
    sdof_d, sdof_r = hybrid(AlphaOS(sdof_model(FRAME), 0.01, ag, alpha=0.0))
    # The frame is the SDOF up to the columns' axial flexibility (stiffness 5e-8 lower).
    assert np.max(np.abs(frame_d - sdof_d)) < 1e-6 * np.max(np.abs(sdof_d))
    assert np.max(np.abs(frame_r - sdof_r)) < 1e-4 * np.max(np.abs(sdof_r))


def test_central_difference_refusals(tmp_path):
    with pytest.raises(ConfigError, match=r'4 free DOFs have no mass \(node 3 DOF 2 among them\): central '
                                          'difference cannot be used .* use integrator alpha_os'):
        OpenSeesIntegrator(MODELS / 'paper_frame_2d.py', 'central_difference', 0.01, np.zeros(10))
    stiff = tmp_path / 'stiff.py'
    stiff.write_text(
        "def build(ops):\n"
        "    ops.model('basic', '-ndm', 1, '-ndf', 1)\n"
        "    ops.node(1, 0.0); ops.node(2, 0.0); ops.fix(1, 1); ops.mass(2, 1.0e6)\n"
        "    ops.uniaxialMaterial('Elastic', 1, 1.0e14)\n"
        "    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)\n"
        "    return {'interface_node': 2, 'interface_dof': 1, 'system': 'FullGeneral'}\n")
    # omega = 1e4 rad/s: limit 2e-4 s.
    OpenSeesIntegrator(stiff, 'central_difference', 1.9e-4, np.zeros(10))
    with pytest.raises(ConfigError, match=r'dt: 0\.01 s is above the central-difference stability limit 0\.0002 s '
                                          r'.*10000 rad/s.*use integrator alpha_os'):
        OpenSeesIntegrator(stiff, 'central_difference', 0.01, np.zeros(10))
    with pytest.raises(ConfigError, match="integrator: 'cr' is not available with model opensees"):
        OpenSeesIntegrator(stiff, 'cr', 0.01, np.zeros(10))
    # The same stiff model at dt = 0.01 s (Omega = 100) with alpha-OS: bounded by its static response
    # M max|ag| / K = 4.5e-9 m.
    d, _ = hybrid(OpenSeesIntegrator(stiff, 'alpha_os', 0.01, record(300)))
    assert np.all(np.isfinite(d)) and np.max(np.abs(d)) < 2 * 1.0e6 * 0.45 / 1.0e14


def test_central_difference_check_counts_tied_dofs_once(tmp_path):
    """Three floor nodes tied by equalDOF are one equation: the eigen check asks for what exists, and the
    limit is that of K over the three masses."""
    tied = tmp_path / 'tied.py'
    tied.write_text(
        "def build(ops):\n"
        "    ops.model('basic', '-ndm', 1, '-ndf', 1)\n"
        "    for i in (1, 2, 3, 4): ops.node(i, 0.0)\n"
        "    ops.fix(1, 1); ops.equalDOF(2, 3, 1); ops.equalDOF(2, 4, 1)\n"
        "    for i in (2, 3, 4): ops.mass(i, 1.0e5)\n"
        "    ops.uniaxialMaterial('Elastic', 1, 3.0e11)\n"
        "    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)\n"
        "    return {'interface_node': 2, 'interface_dof': 1, 'system': 'FullGeneral'}\n")
    integ = OpenSeesIntegrator(tied, 'central_difference', 1.0e-3, np.zeros(10))
    assert integ.omega_max == pytest.approx(1.0e3, rel=1e-9)  # sqrt(3e11 / 3e5)
    with pytest.raises(ConfigError, match=r'stability limit 0\.002 s'):
        OpenSeesIntegrator(tied, 'central_difference', 0.01, np.zeros(10))


@pytest.mark.parametrize('text, message', [
    ('x = 1\n', r'bad\.py: build: the model file defines no build\(ops\) function'),
    ('def build(ops):\n    raise ValueError("no section 7")\n', r'build: build\(ops\) failed \(ValueError: no section 7\)'),
    ('def build(ops):\n    ops.model("basic", "-ndm", 1, "-ndf", 1)\n    ops.node(1, 0.0)\n    return {"interface_dof": 1}\n',
     'interface_node: build\\(ops\\) must name the interface node and DOF'),
    ('def build(ops):\n    ops.model("basic", "-ndm", 1, "-ndf", 1)\n    ops.node(1, 0.0)\n'
     '    return {"interface_node": 5, "interface_dof": 1}\n', 'interface_node: node 5 does not exist'),
    ('def build(ops):\n    ops.model("basic", "-ndm", 1, "-ndf", 1)\n    ops.node(1, 0.0)\n'
     '    return {"interface_node": 1, "interface_dof": 2}\n', "interface_dof: DOF 2 is not one of node 1's 1..1"),
    ('def build(ops):\n    return {"interface_node": 1, "interface_dof": 1, "colour": 2}\n', 'colour: unknown key'),
    ('syntax error here\n', r'bad\.py: cannot be run \(SyntaxError'),
])
def test_model_file_errors_are_one_line_and_name_the_file(tmp_path, text, message):
    f = tmp_path / 'bad.py'
    f.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        OpenSeesIntegrator(f, 'alpha_os', 0.01, np.zeros(10))
    assert '\n' not in str(info.value) and str(f) in str(info.value)
    with pytest.raises(ConfigError, match='OpenSees model file not found'):
        OpenSeesIntegrator(tmp_path / 'none.py', 'alpha_os', 0.01, np.zeros(10))


def _peak_column_strain(p: dict, ag: np.ndarray) -> tuple[float, np.ndarray]:
    """Largest extreme-fibre strain at the base of the first column over the hybrid run, and the targets."""
    import runpy
    depth = runpy.run_path(p['model_file'])['COLUMN'][0]  # the model file's own section depth (m)
    integ = make_integrator(NumericalParams.from_values(p), ag)
    ops = integ.ops
    peak = 0.0
    d = [integ.start()]
    for _ in range(1, integ.total_steps):
        d.append(integ.step(damper(integ.target_velocity)))
        axial, curvature = ops.eleResponse(1, 'section', 1, 'deformation')[:2]
        peak = max(peak, abs(axial) + abs(curvature) * depth / 2)
    return peak, np.array(d)


def test_steel_frame_yields_under_the_case_record_and_not_under_a_small_one():
    """The case's record (El Centro at 3 m/s^2) takes the first-story column base past yield (fy / E =
    1.7e-3) and the response is no longer proportional to the record; at 1/20 of it the frame stays elastic."""
    from rlt_numerical.ground_motion import load_ground_motion
    gm = load_ground_motion('package://rlt_numerical/ground_motions/RSN6_IMPVALL.I_I-ELC180.AT2', dt=0.01,
                            target_pga=3.0, duration=12.0)
    p = {**defaults(PARAMETERS), 'model': 'opensees', 'integrator': 'alpha_os',
         'model_file': str(MODELS / 'steel_frame_3story.py')}
    yield_strain = 345.0e6 / 2.0e11
    strain_big, big = _peak_column_strain(p, gm.acceleration)
    strain_small, small = _peak_column_strain(p, gm.acceleration / 20.0)
    assert strain_big > 1.3 * yield_strain
    assert strain_small < yield_strain
    assert 2 * math.pi / make_integrator(NumericalParams.from_values(p), np.zeros(5)).modes(1)[0] == pytest.approx(1.0, abs=0.35)  # T1 ~ 1 s
    ratio = np.max(np.abs(big)) / (20.0 * np.max(np.abs(small)))
    assert abs(ratio - 1.0) > 0.05
    assert np.max(np.abs(big)) < 0.25  # within the actuator's stroke
