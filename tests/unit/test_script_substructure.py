"""A researcher's OpenSees script as the numerical substructure (rlt_numerical.script_substructure): the script
finds its server in the environment, and its genericClient's trials become the lock-step targets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rlt_common.errors import ModelError, ProtocolError
from rlt_numerical.generic_client import SpecimenMatrices
from rlt_numerical.script_substructure import ScriptConfig, ScriptSubstructure

DT = 0.01
K = 4.0e4
STEPS = 150

#: The SDOF of test_generic_client, its port from the environment; 'own': the spring as a zeroLength element.
SCRIPT = '''
import os, sys
import openseespy.opensees as ops
mode, steps, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
ops.wipe()
ops.model('basic', '-ndm', 1, '-ndf', 1)
ops.node(1, 0.0)
ops.node(2, 0.0)
ops.fix(1, 1)
ops.mass(2, 1000.0)
if mode == 'client':
    ops.element('genericClient', 1, '-node', 1, 2, '-dof', 1, '-dof', 1, '-server',
                int(os.environ['RLT_GENERIC_CLIENT_PORT']), os.environ['RLT_GENERIC_CLIENT_HOST'])
else:
    ops.uniaxialMaterial('Elastic', 1, 4.0e4)
    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)
ops.timeSeries('Trig', 1, 0.0, 100.0, 0.5)
ops.pattern('Plain', 1, 1)
ops.load(2, 100.0)
ops.constraints('Plain'); ops.numberer('Plain'); ops.system('BandGeneral')
ops.algorithm('Linear'); ops.integrator('Newmark', 0.5, 0.25); ops.analysis('Transient')
disp = []
for i in range(steps):
    ops.analyze(1, 0.01)
    disp.append(ops.nodeDisp(2, 1))
ops.wipe()
open(out, 'w').write('\\n'.join(repr(d) for d in disp))
'''


def _cfg(tmp_path: Path, *args: str, steps: int = STEPS, timeout: float = 60.0) -> ScriptConfig:
    script = tmp_path / 'sdof.py'
    script.write_text(SCRIPT)
    return ScriptConfig((sys.executable, str(script), *args), tmp_path, tmp_path / 'logs' / 'script.log', DT, steps,
                        matrices=SpecimenMatrices(stiffness=K), connect_timeout=timeout)


def test_the_script_is_the_substructure_and_equals_its_own_element(tmp_path):
    """Driven in lock step with a spring's force, the script's history is that of the same script with the
    spring as OpenSees' own element, bit for bit; each target is the last step's displacement."""
    targets = []
    with ScriptSubstructure(_cfg(tmp_path, 'client', str(STEPS), str(tmp_path / 'client.txt'))) as sub:
        d = sub.start()
        for _ in range(1, STEPS):
            targets.append(d)
            d = sub.step(K * d)
        targets.append(d)
        sub.finish(K * d)
        facts = sub.describe()
    own = tmp_path / 'own.txt'
    subprocess.run([sys.executable, str(tmp_path / 'sdof.py'), 'own', str(STEPS), str(own)], check=True,
                   capture_output=True, timeout=60)
    assert (tmp_path / 'client.txt').read_text() == own.read_text()
    disp = np.array([float(v) for v in own.read_text().splitlines()])
    # Newmark + Linear asks for the force at the step's predictor, the last step's displacement
    assert targets[0] == 0.0 and np.array_equal(targets[1:], disp[:-1])
    assert facts['element_dofs'] == 2 and facts['requests']['GET_FORCE'] == STEPS


def test_a_script_that_dies_before_connecting_is_named_with_its_last_output(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import sys\nprint("reading frame.tcl")\nsys.exit("WARNING no such element: genericClent")\n')
    cfg = ScriptConfig((sys.executable, str(bad)), tmp_path, tmp_path / 'script.log', DT, STEPS, connect_timeout=30)
    with ScriptSubstructure(cfg) as sub, pytest.raises(ModelError) as exc:
        sub.start()
    msg = str(exc.value)
    assert 'exited with code 1 at step 1' in msg and 'genericClent' in msg and '\n' not in msg


def test_a_script_that_never_connects_times_out_and_is_ended(tmp_path):
    idle = tmp_path / 'idle.py'
    idle.write_text('import time\ntime.sleep(60)\n')
    cfg = ScriptConfig((sys.executable, str(idle)), tmp_path, tmp_path / 'script.log', DT, STEPS, connect_timeout=1.0)
    sub = ScriptSubstructure(cfg)
    with sub, pytest.raises(ModelError, match='did not connect to its genericClient server within 1 s'):
        sub.start()
    assert sub._proc is not None and sub._proc.poll() is not None  # ended by close()


def test_a_script_longer_or_shorter_than_the_case_is_refused(tmp_path):
    with ScriptSubstructure(_cfg(tmp_path, 'client', '5', str(tmp_path / 'a.txt'), steps=3)) as sub:
        d = sub.start()
        d = sub.step(K * d)
        d = sub.step(K * d)
        with pytest.raises(ProtocolError, match='step 4, beyond the test.s 3 steps'):
            sub.finish(K * d)
    with ScriptSubstructure(_cfg(tmp_path, 'client', '2', str(tmp_path / 'b.txt'), steps=3)) as sub:
        d = sub.start()
        d = sub.step(K * d)
        with pytest.raises(ModelError, match='ended after 2 of the test.s 3 steps'):
            sub.step(K * d)
