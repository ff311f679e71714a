"""The run's full configuration as one JSON document, stored in every bag.

The document is enough to analyse the bag and to re-create the run without the case file or the
ground-motion file: it holds every node's validated parameters, the processed excitation the numerical
node integrated (after unit conversion, scaling, cutting and resampling) together with the source file's
path and SHA-256, the software versions, the method and the clock.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import importlib.metadata
import json
import platform
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

from rlt_bringup.case import RunConfig

FORMAT = 'rlt.run_config'
FORMAT_VERSION = 1
_DISTS = ('rosbags', 'numpy', 'scipy', 'ros-jazzy-rclpy')


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return ''


def _git_commit() -> str:
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / '.git').exists():
            try:
                out = subprocess.run(['git', '-C', str(parent), 'describe', '--always', '--dirty', '--abbrev=12'],
                                     capture_output=True, text=True, timeout=5.0)
            except (OSError, subprocess.SubprocessError):
                return ''
            return out.stdout.strip()
    return ''


def software() -> dict[str, str]:
    """Versions of this platform and the libraries a result depends on."""
    from rlt_bringup import __version__
    out = {'rlt': __version__, 'git': _git_commit(), 'python': platform.python_version(),
           'platform': platform.platform(), 'ros_distro': 'jazzy'}
    out.update({d: _version(d) for d in _DISTS})
    return out


def run_config_document(rc: RunConfig, parameters: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """The configuration document of one run (JSON-serialisable).

    Args:
        rc: The validated run configuration.
        parameters: The parameters the nodes are actually started with, if the runner adjusted them
            (e.g. the start gate); default ``rc.params``.

    Raises:
        GroundMotionError: If the ground-motion file cannot be read.
    """
    gm = rc.ground_motion()
    case_path = Path(rc.case_path)
    case_sha = hashlib.sha256(case_path.read_bytes()).hexdigest() if case_path.is_file() else ''
    n = rc.numerical
    return {
        'format': FORMAT, 'format_version': FORMAT_VERSION,
        'created_utc': _dt.datetime.now(_dt.UTC).isoformat(timespec='seconds'),
        'host': socket.gethostname(), 'command': ' '.join(sys.argv),
        'software': software(),
        'case': {'name': rc.case_name, 'path': str(case_path), 'sha256': case_sha},
        'run': rc.label, 'method': rc.method, 'clock': rc.clock, 'reference_velocity': rc.reference_velocity,
        'parameters': parameters if parameters is not None else rc.params,
        'numerical_model': dict(_model_facts(n), model_units=n.get('model_units', 'N-m-s'),
                                notes=list(rc.model_notes), warnings=list(rc.model_warnings)),
        'ground_motion': {
            'file': gm.source, 'sha256': gm.sha256, 'parameter': n['ground_motion_file'],
            'units': n['ground_motion_units'], 'scale': gm.scale, 'target_pga_m_s2': n['target_pga'],
            'duration_s': n['duration'], 'dt_s': gm.dt, 'steps': len(gm.acceleration),
            'description': gm.description,
            'acceleration_m_s2': [float(a) for a in gm.acceleration],
        },
    }


def _model_facts(n: dict[str, Any]) -> dict[str, Any]:
    """Model, integrator and the model file's SHA-256 (the file itself is not copied into the bag)."""
    facts: dict[str, Any] = {'model': n['model'], 'integrator': n['integrator'], 'model_file': n['model_file']}
    if n['model_file']:
        from rlt_numerical.ground_motion import resolve_path
        p = resolve_path(n['model_file'])
        facts['model_file_resolved'] = str(p)
        facts['model_file_sha256'] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else ''
    return facts


def write_run_config(rc: RunConfig, path: Path, parameters: dict[str, dict[str, Any]] | None = None,
                     extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write :func:`run_config_document` to ``path`` (JSON), with ``extra`` sections (a resumed run's
    ``resume``), and return it."""
    doc = run_config_document(rc, parameters)
    doc.update(extra or {})
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1))
    return doc
