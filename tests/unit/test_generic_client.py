"""The server side of OpenSees' genericClient element (rlt_numerical.generic_client), against OpenSeesPy's own
client over loopback, and its parsers under property tests."""

from __future__ import annotations

import socket
import struct
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rlt_common.errors import ProtocolError
from rlt_numerical.generic_client import (
    SETUP_BYTES,
    Action,
    ElementMap,
    Session,
    Setup,
    SpecimenMatrices,
    StepTracker,
    answer,
    serve_tcp,
)

DT = 0.01
K = 4.0e4  # N/m: the served spring
SPRING = SpecimenMatrices(stiffness=K)

#: An SDOF (1000 kg on a 40 kN/m spring, a sine load) with the spring as OpenSees' own zeroLength element
#: ('own') or as a genericClient between the two nodes, served ('client'). Args: MODE PORT OUT INTEGRATOR ALGO DT
#: STEPS; PORT 'env': the server's port and address from the environment (rlt_numerical.script_substructure).
SCRIPT = '''
import os, sys
import openseespy.opensees as ops
mode, port, out, integrator, algorithm = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5]
dt, steps = float(sys.argv[6]), int(sys.argv[7])
host = os.environ.get('RLT_GENERIC_CLIENT_HOST', '127.0.0.1')
port = int(os.environ['RLT_GENERIC_CLIENT_PORT']) if port == 'env' else int(port)
ops.wipe()
ops.model('basic', '-ndm', 1, '-ndf', 1)
ops.node(1, 0.0)
ops.node(2, 0.0)
ops.fix(1, 1)
ops.mass(2, 1000.0)
if mode == 'client':
    ops.element('genericClient', 1, '-node', 1, 2, '-dof', 1, '-dof', 1, '-server', port, host)
else:
    ops.uniaxialMaterial('Elastic', 1, 4.0e4)
    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)
ops.timeSeries('Trig', 1, 0.0, 100.0, 0.5)
ops.pattern('Plain', 1, 1)
ops.load(2, 100.0)
ops.constraints('Plain')
ops.numberer('Plain')
ops.system('BandGeneral')
ops.test('NormDispIncr', 1e-14, 20)
ops.algorithm(algorithm)
if integrator == 'Newmark':
    ops.integrator('Newmark', 0.5, 0.25)
else:
    ops.integrator(integrator, 0.5)
ops.analysis('Transient')
disp = []
for i in range(steps):
    if ops.analyze(1, dt) != 0:
        break
    disp.append(ops.nodeDisp(2, 1))
ops.wipe()
open(out, 'w').write('\\n'.join(repr(d) for d in disp))
'''


def _script(tmp_path: Path) -> Path:
    f = tmp_path / 'sdof.py'
    f.write_text(SCRIPT)
    return f


def _serve(tmp_path: Path, measure, integrator: str = 'Newmark', algorithm: str = 'Linear', dt: float = DT,
           matrices: SpecimenMatrices = SPRING) -> tuple[dict, subprocess.CompletedProcess]:
    """Run the script's client against serve_tcp on an ephemeral loopback port (listening before it starts)."""
    srv = socket.socket()
    srv.bind(('127.0.0.1', 0))
    srv.listen(1)
    srv.settimeout(60)
    got: dict = {}

    def run() -> None:
        try:
            conn, _ = srv.accept()
            with conn:
                got['session'] = serve_tcp(conn, DT, (1.0, 1.0), matrices, measure)
        except Exception as exc:  # noqa: BLE001 - the test reads it
            got['error'] = exc
    th = threading.Thread(target=run, daemon=True)
    th.start()
    out = tmp_path / f'client-{integrator}-{algorithm}.txt'
    p = subprocess.Popen([sys.executable, str(_script(tmp_path)), 'client', str(srv.getsockname()[1]), str(out),
                          integrator, algorithm, repr(dt), '200'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    th.join(120)
    srv.close()
    if 'error' in got:  # a refused script waits for an answer that never comes (OpenSees' client blocks): end it
        p.kill()
    stdout, stderr = p.communicate(timeout=60)
    p = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
    got['disp'] = out.read_text() if out.exists() else ''
    return got, p


def _own(tmp_path: Path, integrator: str = 'Newmark') -> str:
    out = tmp_path / f'own-{integrator}.txt'
    p = subprocess.run([sys.executable, str(_script(tmp_path)), 'own', '0', str(out), integrator, 'Linear', repr(DT), '200'],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return out.read_text()


def test_a_served_spring_equals_opensees_own_element_bit_for_bit(tmp_path):
    """A linear spring served as the element's force (q = (-k u, k u), u = u2 - u1) and stiffness gives the
    displacement history of the same script with the spring as OpenSees' own zeroLength element, bit for bit,
    and the exchange is the one read from OpenSees' sources (200 steps of Newmark + Linear)."""
    calls: list[tuple[int, float, float]] = []

    def measure(step: int, u: float, t: float) -> float:
        calls.append((step, u, t))
        return K * u
    got, p = _serve(tmp_path, measure)
    assert p.returncode == 0 and 'error' not in got, (p.stderr[-2000:], got.get('error'))
    assert got['disp'] == _own(tmp_path) and len(got['disp'].splitlines()) == 200
    s: Session = got['session']
    assert {a.name: n for a, n in s.counts.items() if n} == {
        'SET_TRIAL_RESPONSE': 401, 'GET_FORCE': 200, 'GET_TANGENT_STIFF': 200, 'GET_DAMP': 400, 'GET_MASS': 1,
        'COMMIT_STATE': 200, 'DIE': 1}
    # one target per step, at the step's time
    assert [c[0] for c in calls] == list(range(1, 201))
    assert np.allclose([c[2] for c in calls], DT * np.arange(1, 201), rtol=1e-12, atol=0)
    disp = np.array([float(v) for v in got['disp'].splitlines()])
    assert np.array_equal([c[1] for c in calls][1:], disp[:-1])  # each step's target: the last step's result


def test_an_explicit_integrator_is_served_one_target_per_step(tmp_path):
    """NewmarkExplicit (the explicit scheme a hybrid test uses): one measurement per step, and the history equals
    OpenSees' own element's. (A 2-D frame's NewmarkExplicit asks twice per step with one trial: the repeat is
    served from the one measurement, below.)"""
    calls: list[int] = []

    def measure(step: int, u: float, t: float) -> float:
        calls.append(step)
        return K * u
    got, p = _serve(tmp_path, measure, integrator='NewmarkExplicit')
    assert p.returncode == 0 and 'error' not in got, (p.stderr[-2000:], got.get('error'))
    s: Session = got['session']
    assert s.counts[Action.GET_FORCE] >= 200 and calls == list(range(1, 201))
    assert got['disp'] == _own(tmp_path, 'NewmarkExplicit')


def test_an_iterating_algorithm_is_refused_at_its_first_step(tmp_path):
    """Newton changes the trial displacement within a step (here on a stiffening spring): refused in one line at
    step 1, naming the algorithms that fit."""
    got, p = _serve(tmp_path, lambda step, u, t: K * u + 1e12 * u ** 3, algorithm='Newton')
    err = got.get('error')
    assert isinstance(err, ProtocolError), got
    msg = str(err)
    assert 'step 1' in msg and 'algorithm iterates' in msg and 'algorithm Linear' in msg and '\n' not in msg


def test_a_script_time_step_other_than_the_case_is_refused_naming_both(tmp_path):
    got, p = _serve(tmp_path, lambda step, u, t: K * u, dt=0.02)
    err = got.get('error')
    assert isinstance(err, ProtocolError) and "dt 0.02 s, but the case's dt is 0.01 s" in str(err), got


def test_a_script_that_closes_mid_step_is_named_and_one_that_ends_after_a_commit_is_not():
    setup = Setup(1, 256)

    def client(msgs: list[bytes]) -> Exception | Session:
        with socket.create_server(('127.0.0.1', 0)) as srv:
            a = socket.create_connection(srv.getsockname())
            b, _ = srv.accept()
        with a, b:
            a.sendall(setup.pack() + b''.join(msgs))
            a.shutdown(socket.SHUT_WR)
            try:
                return serve_tcp(b, DT, (1.0, 1.0), SpecimenMatrices(), lambda s, u, t: 2.0 * u)
            except ProtocolError as exc:
                return exc

    def msg(action: Action, d: float = 0.0, t: float = 0.0) -> bytes:
        v = np.zeros(256)
        v[0], v[1], v[4] = float(action), d, t
        return v.tobytes()
    trial = [msg(Action.SET_TRIAL_RESPONSE, 1e-3, DT), msg(Action.GET_FORCE)]
    cut = client(trial)
    assert isinstance(cut, ProtocolError) and 'during step 1 (before its commitState)' in str(cut)
    done = client([*trial, msg(Action.COMMIT_STATE)])
    assert isinstance(done, Session) and done.steps.committed == 1 and not done.ended
    died = client([*trial, msg(Action.COMMIT_STATE), msg(Action.DIE)])
    assert isinstance(died, Session) and died.ended
    # a second getForce at one time with the same displacement (another velocity): the same target, answered
    # from its one measurement; a third trial of that time with another displacement: an iterating algorithm
    twice = client([*trial, msg(Action.SET_TRIAL_RESPONSE, 1e-3, DT), msg(Action.GET_FORCE), msg(Action.COMMIT_STATE)])
    assert isinstance(twice, Session) and twice.steps.step == 1 and twice.counts[Action.GET_FORCE] == 2
    moved = client([*trial, msg(Action.SET_TRIAL_RESPONSE, 2e-3, DT), msg(Action.GET_FORCE)])
    assert isinstance(moved, ProtocolError) and 'changed within the step' in str(moved)
    early = client([msg(Action.GET_FORCE)])
    assert isinstance(early, ProtocolError) and 'before any setTrialResponse' in str(early)
    nan = client([msg(Action.SET_TRIAL_RESPONSE, float('nan'), DT), msg(Action.GET_FORCE)])
    assert isinstance(nan, ProtocolError) and 'step 1' in str(nan) and 'not finite' in str(nan)


@given(nb=st.integers(1, 64), extra=st.integers(0, 4000))
@settings(max_examples=200, deadline=None)
def test_a_setup_that_genericclient_sends_parses_to_its_sizes(nb, extra):
    size = max(1 + 3 * nb + 1, nb * nb) + extra
    s = Setup.parse(Setup(nb, size).pack())
    assert (s.nb, s.data_size, s.message_bytes) == (nb, size, 8 * size)


@given(data=st.one_of(st.binary(min_size=SETUP_BYTES, max_size=SETUP_BYTES), st.binary(max_size=2 * SETUP_BYTES)))
@settings(max_examples=300, deadline=None)
def test_any_bytes_as_a_setup_are_a_valid_setup_or_one_line_naming_the_field(data):
    try:
        s = Setup.parse(data)
    except ProtocolError as exc:
        assert str(exc).startswith('genericClient setup: ') and '\n' not in str(exc)
    else:
        assert s.pack() == data


@given(field=st.integers(0, 10), value=st.integers(-2 ** 31, 2 ** 31 - 1))
@settings(max_examples=300, deadline=None)
def test_a_changed_setup_field_is_refused_unless_it_stays_valid(field, value):
    v = list(struct.unpack('=11i', Setup(2, 256).pack()))
    v[field] = value
    data = struct.pack('=11i', *v)
    try:
        s = Setup.parse(data)
    except ProtocolError:
        return
    assert s.pack() == data  # only a change that is itself a genericClient's setup passes


@given(code=st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=300, deadline=None)
def test_an_action_code_is_one_that_genericclient_sends_or_refused(code):
    setup = Setup(1, 8)
    v = np.zeros(8)
    v[0] = code
    try:
        req = Session(setup, DT, (1.0, 1.0), SpecimenMatrices(), lambda s, u, t: 0.0).handle(v.tobytes())
    except ProtocolError as exc:
        assert 'is not one that genericClient sends' in str(exc) or 'before any setTrialResponse' in str(exc)
    else:
        assert code in {a.value for a in Action} and isinstance(req, bytes)


def test_the_element_maps_to_the_actuator_in_the_script_units():
    m = ElementMap(2, length=0.0254, force=4448.2216152605)  # kip-in-s
    assert m.command(np.array([1.0, 3.0])) == pytest.approx(2 * 0.0254)
    assert np.allclose(m.forces(4448.2216152605), [-1.0, 1.0])
    one = ElementMap(1)
    assert one.command(np.array([0.5])) == 0.5 and one.forces(3.0).tolist() == [3.0]
    with pytest.raises(ProtocolError, match='3 basic DOFs'):
        ElementMap(3)
    # a matrix answer is nb x nb, column-major, in the first entries of the message
    setup = Setup(2, 10)
    wire = np.frombuffer(answer(setup, np.array([[1.0, 2.0], [3.0, 4.0]])), dtype='=f8')
    assert wire.tolist() == [1.0, 3.0, 2.0, 4.0, 0, 0, 0, 0, 0, 0]
    with pytest.raises(ValueError):
        StepTracker(0.0)
