"""A researcher's own OpenSees model (issue 8): the backend owns the analysis, the common slips are refused or
corrected with the documented message, units are converted at the boundary, ``rlt model check`` reports
the model, and the shipped published example agrees with an independent OpenSees analysis."""

import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from test_opensees import hybrid  # the damper model closing the loop, as for the shipped models

from rlt_common.errors import ConfigError
from rlt_numerical.opensees_model import OpenSeesIntegrator
from rlt_numerical.preflight import DAMPER_LIMIT, Level, check_damper
from rlt_numerical.units import INCH_M, KIP_N, Units

HERE = Path(__file__).resolve().parent
M = HERE / 'models'
REPO = HERE.parents[1]
SHIPPED = REPO / 'ros2_ws' / 'src' / 'rlt_numerical' / 'models'
DT = 0.01


def record(n: int = 400) -> np.ndarray:
    """A short record (m/s^2) starting at rest, strong enough to move the small frame by millimetres."""
    t = np.arange(n) * DT
    return 3.0 * (np.sin(2 * math.pi * 1.3 * t) + 0.4 * np.sin(2 * math.pi * 4.1 * t)) * np.minimum(t / 0.5, 1.0)


def run(name: str, integrator: str = 'alpha_os', units: Units = Units.N_M_S, ag=None, dt: float = DT, **kw):
    integ = OpenSeesIntegrator(M / name, integrator, dt, record() if ag is None else ag, alpha=-0.05, units=units,
                               **kw)
    return integ, *hybrid(integ)


@pytest.fixture(scope='module')
def corrected():
    return run('frame_gravity.py')


def test_the_documented_pattern_has_its_gravity_state_as_the_initial_state(corrected):
    integ, d, _r = corrected
    f = integ.facts
    assert f.build_time == 0.0 and f.loads_held == (1,)
    assert f.total_mass == pytest.approx(4.0e4) and f.interface_mass == pytest.approx(2.0e4)
    assert 1e-3 < np.max(np.abs(d)) < 0.1  # millimetres to centimetres: a dynamic response


@pytest.mark.parametrize('slip, note', [
    ('slip_gravity_left.py', "set up an analysis of its own (ops.analysis('Static'), ops.analyze(10), "
                             "ops.loadConst('-time', 0.0)): wiped"),
    ('slip_no_load_const.py', 'left the model at time 1 s'),
])
def test_gravity_slips_give_the_corrected_models_peak(corrected, slip, note):
    """Slips 1 and 2: the gravity analysis left in place, or gravity without loadConst: the backend wipes the
    analysis, holds the loads and sets the time to 0, with a note; the response is the corrected model's."""
    integ, d, r = run(slip)
    _, d0, r0 = corrected
    assert any(note in n for n in integ.facts.notes), integ.facts.notes
    assert abs(np.max(np.abs(d)) - np.max(np.abs(d0))) <= 1e-9 * np.max(np.abs(d0))
    np.testing.assert_allclose(d, d0, rtol=0, atol=1e-9 * np.max(np.abs(d0)))
    np.testing.assert_allclose(r, r0, rtol=0, atol=1e-9 * np.max(np.abs(r0)))


def test_a_transient_analysis_kept_in_build_does_not_shift_the_record(corrected):
    """Slip 3: build's own analyze(10, 0.02) advanced the model clock to 0.2 s (the record would start 20 steps
    late): the time is set to 0, with a note naming the commands."""
    integ, d, _r = run('slip_transient_kept.py')
    _, d0, _ = corrected
    assert any('left the model at time 0.2 s' in n and 'ops.analyze(10, 0.02)' in n for n in integ.facts.notes)
    np.testing.assert_allclose(d, d0, rtol=0, atol=1e-9 * np.max(np.abs(d0)))


@pytest.mark.parametrize('slip, key, text', [
    ('slip_no_mass.py', 'mass', 'no mass at all (9 free DOFs, none with mass)'),
    ('slip_massless_interface.py', 'interface_node', 'node 5 DOF 1 (the interface) has no mass'),
    ('slip_trailing_wipe.py', 'build', 'the model is empty: build(ops) left no nodes'),
])
def test_slips_that_would_be_silently_wrong_are_refused_in_one_line(slip, key, text):
    with pytest.raises(ConfigError) as exc:
        run(slip)
    msg = str(exc.value)
    assert '\n' not in msg and exc.value.key == key and text in msg and str(M / slip) in msg, msg


def test_the_stability_check_does_not_depend_on_what_build_ran():
    """Slip 7: build ran eigen -fullGenLapack (a second one finds no EigenSOE): the central-difference check
    has its own solve and gives the same limit as for the model without it (dt 1 ms: the beam's axial mode
    at mid-span is stiff)."""
    with_eigen, d1, _ = run('slip_eigen_in_build.py', 'central_difference', dt=0.001)
    src = (M / 'slip_eigen_in_build.py').read_text().replace(', eigen=True', '')
    plain = M / '_no_eigen_tmp.py'
    plain.write_text(src)
    try:
        without, d2, _ = run(plain.name, 'central_difference', dt=0.001)
    finally:
        plain.unlink()
    assert with_eigen.facts.dt_limit == pytest.approx(without.facts.dt_limit, rel=1e-12)
    assert 0.001 < with_eigen.facts.dt_limit
    np.testing.assert_array_equal(d1, d2)


@pytest.mark.parametrize('name, units', [('frame_gravity_kip_in.py', Units.KIP_IN_S),
                                         ('frame_gravity_kn_mm.py', Units.KN_MM_S)])
def test_a_kip_inch_or_kn_mm_model_equals_its_si_conversion(corrected, name, units):
    """The target leaves the model and the force enters it through the units' factors: both histories equal
    the SI model's."""
    _, d0, r0 = corrected
    integ, d, r = run(name, units=units)
    assert integ.facts.total_mass == pytest.approx(4.0e4, rel=1e-12)  # reported in kg
    np.testing.assert_allclose(d, d0, rtol=0, atol=1e-9 * np.max(np.abs(d0)))
    np.testing.assert_allclose(r, r0, rtol=0, atol=1e-9 * np.max(np.abs(r0)))
    assert Units.KIP_IN_S.mass == pytest.approx(KIP_N / INCH_M) and Units.KN_MM_S.mass == pytest.approx(1e6)


def test_an_unconverted_kip_inch_model_is_refused_by_the_damper_rule():
    """Slip 6: the kip-in model run as if it were SI: 0.11 'kg' at the interface, the paper's damper makes
    dt c_eff / m far above 2."""
    integ = OpenSeesIntegrator(M / 'frame_gravity_kip_in.py', 'alpha_os', DT, record(), units=Units.N_M_S)
    found = check_damper(integ.facts, DT, 4000.0, 0.5, 0.1, 'test')
    assert found is not None and found.level is Level.ERROR and 'node 3 DOF 1' in found.message
    ratio = float(found.message.split('dt c_eff / m = ')[1].split()[0])
    m = 2.0e4 / Units.KIP_IN_S.mass  # the mass in kip s^2/in read as kg
    assert ratio == pytest.approx(DT * 4000.0 * 0.1 ** -0.5 / m, rel=5e-3) and ratio > DAMPER_LIMIT  # 3 digits
    # the same model with its units named passes
    ok = OpenSeesIntegrator(M / 'frame_gravity_kip_in.py', 'alpha_os', DT, record(), units=Units.KIP_IN_S)
    assert check_damper(ok.facts, DT, 4000.0, 0.5, 0.1, 'test') is None


def test_a_failing_opensees_command_of_build_is_named_and_its_output_kept_apart(tmp_path):
    f = tmp_path / 'bad.py'
    f.write_text("def build(ops):\n    ops.model('basic', '-ndm', 2, '-ndf', 3)\n    ops.node(1, 0.0, 0.0)\n"
                 "    ops.element('noSuchElement', 1, 1, 1)\n    return {}\n")
    lines: list[str] = []
    with pytest.raises(ConfigError) as exc:
        OpenSeesIntegrator(f, 'alpha_os', DT, record(), on_output=lines.append)
    msg = str(exc.value)
    assert "ops.element('noSuchElement', 1, 1, 1) failed in build(ops)" in msg and '\n' not in msg
    assert 'WARNING' not in msg  # OpenSees' own words go to the log
    assert any('noSuchElement' in line for line in lines), lines
    # read through the process's own descriptor: no log file is left by name, even for a killed process
    assert not list(Path(tempfile.gettempdir()).glob(f'rlt-opensees-{os.getpid()}-*'))


def test_opensees_messages_without_a_line_break_are_split():
    from rlt_numerical.opensees_model import OpenSeesOutput
    out = OpenSeesOutput()
    with tempfile.TemporaryFile() as f:
        f.write(b"WARNING - the 'fullGenLapack' eigen solver is VERY SLOW. Consider using the default"
                b' eigen solver.WARNING DirectIntegrationAnalysis::eigen() - no EigenSOE has been set\n')
        f.flush()
        out.fd = f.fileno()
        assert out.take() == ["WARNING - the 'fullGenLapack' eigen solver is VERY SLOW. Consider using the default "
                              'eigen solver.', 'WARNING DirectIntegrationAnalysis::eigen() - no EigenSOE has been set']
        assert out.take() == []
        f.write(b'WARNING later\n')
        f.flush()
        assert out.take() == ['WARNING later']


def _rlt(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(REPO / '.venv' / 'bin' / 'rlt'), *args], capture_output=True, text=True, timeout=120)


def test_model_check_reports_the_shipped_published_example():
    r = _rlt('model', 'check', 'package://rlt_numerical/models/rc_portal_frame_kip_in.py', '--case', 'rc-frame-kip-in')
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert '(units kip-in-s; case rc-frame-kip-in: dt 0.01 s' in out
    assert 'nodes 4, free DOFs 6 (4 with mass); total mass in DOF 1: 163.162 t (0.931677 kip s^2/in)' in out
    assert 'interface: node 3 DOF 1, mass 81.5808 t' in out
    t1 = float(out.split('T1 = ')[1].split()[0])
    assert 0.3 < t1 < 0.5  # the published frame's first mode (stiff RC portal)
    assert "loads held constant: pattern 1" in out and "ops.analysis('Static'); ops.analyze(10)" in out
    assert 'damper rule: dt c_eff / m = ' in out and out.rstrip().endswith('would run')


@pytest.mark.parametrize('name, case', [('paper_frame_2d.py', 'frame-opensees'),
                                        ('steel_frame_3story.py', 'frame-opensees-nonlinear'),
                                        ('sdof_frame.py', 'paper-simulation'),
                                        ('template.py', 'paper-simulation')])
def test_model_check_reports_the_shipped_models(name, case):
    r = _rlt('model', 'check', str(SHIPPED / name), '--case', case)
    assert r.returncode == 0, r.stderr + r.stdout
    assert 'rlt model check: 0 errors' in r.stdout and 'modes: T1 = ' in r.stdout


def test_model_check_refuses_a_slip_with_exit_2_and_names_it():
    r = _rlt('model', 'check', str(M / 'slip_massless_interface.py'))
    assert r.returncode == 2
    assert 'error: interface_node: node 5 DOF 1 (the interface) has no mass' in r.stdout
    assert r.stdout.rstrip().endswith('refused (exit 2)')
    r = _rlt('model', 'check', str(M / 'frame_gravity_kip_in.py'))  # kip-in read as SI: the damper rule
    assert r.returncode == 2 and 'dt c_eff / m = ' in r.stdout and 'refused from 2' in r.stdout
    r = _rlt('model', 'check', str(M / 'frame_gravity_kip_in.py'), '--units', 'kip-in-s')
    assert r.returncode == 0, r.stdout


def test_the_shipped_example_elastic_variant_agrees_with_an_independent_opensees_analysis(tmp_path):
    """Without the damper (R = 0), our backend (AlphaOS, alpha 0: average acceleration for a linear model)
    against OpenSees' own Newmark average-acceleration transient analysis of the same elastic model with
    the same gravity first, in plain OpenSees (its own process): the peak to 1 %."""
    wrapper = tmp_path / 'elastic.py'
    wrapper.write_text(f'import runpy\n_m = runpy.run_path({str(SHIPPED / "rc_portal_frame_kip_in.py")!r})\n\n\n'
                       'def build(ops):\n    return _m["build"](ops, elastic=True)\n')
    ag = record(600)
    integ = OpenSeesIntegrator(wrapper, 'alpha_os', DT, ag, alpha=0.0, units=Units.KIP_IN_S)
    d = [integ.start()]
    for _ in range(1, integ.total_steps):
        d.append(integ.step(0.0))
    ours = np.max(np.abs(d))
    script = f'''
import runpy, numpy as np
import openseespy.opensees as ops
m = runpy.run_path({str(SHIPPED / "rc_portal_frame_kip_in.py")!r})
ops.wipe()
m["build"](ops, elastic=True)
ops.wipeAnalysis()
ag = np.array({list(map(float, ag))!r}) / 0.0254
ops.timeSeries("Path", 2, "-dt", {DT}, "-values", *ag)
ops.pattern("UniformExcitation", 2, 1, "-accel", 2)
ops.system("BandGeneral"); ops.numberer("RCM"); ops.constraints("Transformation")
ops.test("NormDispIncr", 1e-12, 20); ops.algorithm("Newton"); ops.integrator("Newmark", 0.5, 0.25)
ops.analysis("Transient")
u0 = ops.nodeDisp(3, 1); peak = 0.0
for i in range({len(ag) - 1}):
    assert ops.analyze(1, {DT}) == 0
    peak = max(peak, abs(ops.nodeDisp(3, 1) - u0))
print(peak * 0.0254)
'''
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    independent = float(r.stdout.split()[-1])
    assert 1e-4 < independent  # moves by more than 0.1 mm
    assert abs(ours - independent) <= 0.01 * independent, (ours, independent)


def test_units_parse_names_the_bad_value():
    assert Units.parse('KIP-IN-S') is Units.KIP_IN_S
    with pytest.raises(ConfigError) as exc:
        Units.parse('lbf-ft-s', 'case.yaml', 'nodes.numerical_node.model_units')
    assert "unknown units 'lbf-ft-s' (known: N-m-s, kip-in-s, kN-mm-s)" in str(exc.value)
    assert 'case.yaml' in str(exc.value) and 'model_units' in str(exc.value)



def test_rlt_run_refuses_an_unconverted_model_in_one_line_before_anything_starts(tmp_path):
    """The shipped kip-in-s case with its units dropped: refused at validation (exit 2), one line naming the
    model file, the case and the rule; no results folder made."""
    out = tmp_path / 'o'
    r = _rlt('run', 'rc-frame-kip-in', '--set', 'numerical_node.model_units=N-m-s', '--duration', '1', '--out',
             str(out))
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert '\n' not in line and line.startswith('rlt: error: ') and 'rc_portal_frame_kip_in.py' in line
    assert 'rc-frame-kip-in.yaml' in line and 'dt c_eff / m = ' in line and 'refused from 2' in line
    assert not out.exists()
