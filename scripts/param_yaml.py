"""Rewrite the ``ros__parameters`` body of a node's YAML from its ParamSpec tuple (defaults, with the
description, unit and range of each as a comment); the header comment lines of the file are kept.

    .venv/bin/python scripts/param_yaml.py   # all node YAMLs (tests/unit/test_config.py checks they match)
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
NODES = {'numerical_node': ('rlt_numerical', 'rlt_numerical.params'),
         'restart_node': ('rlt_restart_module', 'rlt_restart_module.params'),
         'actuator_node': ('rlt_actuator_sim', 'rlt_actuator_sim.params'),
         'recorder_node': ('rlt_recorder', 'rlt_recorder.params'),
         'dashboard_node': ('rlt_dashboard', 'rlt_dashboard.params')}


def _value(v: object) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return v if v.isidentifier() else json.dumps(v)
    return repr(v)


def _comment(spec) -> str:
    text = spec.description
    if spec.unit:
        text += f' [{spec.unit}]'
    if spec.choices:
        text += f' ({" | ".join(spec.choices)})'
    elif spec.type in (int, float) and (spec.minimum is not None or spec.maximum is not None):
        parts = []
        if spec.minimum is not None:
            parts.append(f'{">" if spec.exclusive_minimum else ">="} {spec.minimum!r}')
        if spec.maximum is not None:
            parts.append(f'<= {spec.maximum!r}')
        text += f' ({", ".join(parts)})'
    return text


def render(node: str) -> str:
    pkg, module = NODES[node]
    specs = importlib.import_module(module).PARAMETERS
    path = SRC / pkg / 'config' / f'{node}.yaml'
    header = [ln for ln in path.read_text().splitlines() if ln.startswith('#')]
    body = [f'{node}:', '  ros__parameters:']
    for s in specs:
        line = f'    {s.name}: {_value(s.default)}'
        body.append(f'{line:<48}# {_comment(s)}' if len(line) < 48 else f'{line}  # {_comment(s)}')
    return '\n'.join(header + body) + '\n'


if __name__ == '__main__':
    for node, (pkg, _) in NODES.items():
        path = SRC / pkg / 'config' / f'{node}.yaml'
        new = render(node)
        if new != path.read_text():
            path.write_text(new)
            print(f'rewrote {path}')
