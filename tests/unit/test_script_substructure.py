"""A researcher's OpenSees script as the numerical substructure (rlt_numerical.script_substructure): the script
finds its server in the environment, and its genericClient's trials become the lock-step targets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_generic_client import SCRIPT  # the SDOF client, its port from the environment here

from rlt_common.errors import ModelError, ProtocolError
from rlt_numerical.generic_client import SpecimenMatrices
from rlt_numerical.script_substructure import ScriptConfig, ScriptSubstructure

DT = 0.01
K = 4.0e4
STEPS = 150


def _cfg(tmp_path: Path, mode: str, script_steps: str, out: str, steps: int = STEPS) -> ScriptConfig:
    script = tmp_path / 'sdof.py'
    script.write_text(SCRIPT)
    return ScriptConfig((sys.executable, str(script), mode, 'env', out, 'Newmark', 'Linear', repr(DT), script_steps),
                        tmp_path, tmp_path / 'logs' / 'script.log', DT, steps, matrices=SpecimenMatrices(stiffness=K))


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
    subprocess.run([sys.executable, str(tmp_path / 'sdof.py'), 'own', '0', str(own), 'Newmark', 'Linear', repr(DT),
                    str(STEPS)], check=True, capture_output=True, timeout=60)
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
