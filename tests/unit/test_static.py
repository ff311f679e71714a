"""The static checks of the test command (issue 9): ruff with the project's rules (ruff.toml), mypy (mypy.ini:
strict on the pure cores, normal elsewhere), the import graph of the workspace's modules (no circle), and the
sizes the architecture keeps (no module over 400 lines, the actuator node within 250)."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / 'ros2_ws' / 'src'
BIN = Path(sys.executable).parent
PACKAGES = sorted(p.name for p in SRC.glob('rlt_*') if (p / p.name / '__init__.py').is_file())


def test_ruff_finds_nothing():
    r = subprocess.run([str(BIN / 'ruff'), 'check', '--no-cache', '--output-format', 'concise', '.'], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_mypy_finds_nothing(tmp_path):
    # A cache of its own: another test run on this host must not share (or corrupt) it.
    cmd = [sys.executable, '-m', 'mypy', '--config-file', str(ROOT / 'mypy.ini'), '--cache-dir', str(tmp_path)]
    for p in PACKAGES:
        cmd += ['-p', p]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and 'Success: no issues found' in r.stdout, r.stdout + r.stderr
    assert len(PACKAGES) >= 7  # every package of the workspace is checked, not a part


def _imports() -> dict[str, set[str]]:
    """``{module: the workspace modules it imports}``, at any depth of the file (lazy imports count)."""
    mods = {f'{f.parent.name}.{f.stem}': f for f in SRC.glob('rlt_*/rlt_*/*.py') if f.stem != '__init__'}
    graph: dict[str, set[str]] = {}
    for name, f in mods.items():
        deps: set[str] = set()
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                deps |= {m for m in [node.module] + [f'{node.module}.{a.name}' for a in node.names] if m in mods}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in mods}
        graph[name] = deps - {name}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_module_imports_itself_round_a_circle():
    graph = _imports()
    assert len(graph) > 50 and 'rlt_actuator_sim.backends' in graph['rlt_actuator_sim.actuator_node']
    assert _circles(graph) == []
    # the check finds one when there is one
    assert _circles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]


def test_no_type_ignore_on_parameter_plumbing():
    hits = [f'{f.relative_to(ROOT)}:{k}' for f in SRC.glob('rlt_*/rlt_*/*.py')
            for k, line in enumerate(f.read_text().splitlines(), 1) if 'type: ignore[arg-type]' in line]
    assert hits == []


def test_modules_stay_within_the_architecture_sizes():
    sizes = {str(f.relative_to(SRC)): len(f.read_text().splitlines()) for f in SRC.glob('rlt_*/rlt_*/*.py')}
    assert len(sizes) > 50
    assert {m: n for m, n in sizes.items() if n > 400} == {}
    assert sizes['rlt_actuator_sim/rlt_actuator_sim/actuator_node.py'] <= 250


def test_the_hardware_interface_stays_narrow():
    """ros2_control's shape: a lifecycle, write and read, a declared clock; one member more per clock."""
    from rlt_actuator_sim.hardware import HardwareInterface, QueuedHardware, TickedHardware
    base = {n for n in vars(HardwareInterface) if not n.startswith('_')}
    assert base == {'clock', 'stroke_limit', 'initial_position', 'samples_played', 'activate', 'deactivate',
                    'write', 'read', 'service', 'abort'}
    assert {n for n in vars(TickedHardware) if not n.startswith('_')} - base == {'step'}
    assert {n for n in vars(QueuedHardware) if not n.startswith('_')} - base == {'start'}
