"""What the dashboard needs of a run's recorded configuration and of its lab-time plan (pure Python).

The configuration is the document the recorder latches on ``rlt/run_config`` and stores in the bag
(``rlt.run_config``); the plan is the JSON ``rlt run --dashboard`` writes beside the run's parameters
(:func:`plan_document`), from :class:`rlt_bringup.plan.RunPlan`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rlt_common.errors import ConfigError

#: The actuator's interlock limits the dashboard shows margins of: ``(parameter, what is compared, unit)``.
LIMITS = (('stroke_limit', '|command|', 'm'), ('velocity_limit', '|command velocity|', 'm/s'),
          ('acceleration_limit', '|command acceleration|', 'm/s^2'), ('jump_limit', '|command change|', 'm'),
          ('force_limit', '|measured force|', 'N'))


@dataclass(frozen=True)
class RunFacts:
    """The facts of one run the views need.

    Attributes:
        run: The run's name (``rlt-1``); ``''`` when unknown.
        case: The case's name.
        method: ``rlt`` or ``rtht``.
        clock: ``realtime`` or ``accelerated``.
        sample_period: The stream's sample period (s).
        dt: The integration step (s).
        total_steps: N.
        repeat_tolerance: The repeatability check's tolerance (-); NaN for RTHT.
        limits: ``{parameter: value}`` of :data:`LIMITS` (SI units).
        actuator_hardware: ``simulated`` or ``udp``.
    """

    run: str = ''
    case: str = ''
    method: str = ''
    clock: str = ''
    sample_period: float = 1e-3
    dt: float = 0.01
    total_steps: int = 0
    repeat_tolerance: float = math.nan
    limits: dict[str, float] = field(default_factory=dict)
    actuator_hardware: str = ''


def _num(d: Mapping[str, Any], key: str, default: float) -> float:
    v = d.get(key, default)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else default


def facts_from_config(doc: Mapping[str, Any]) -> RunFacts:
    """:class:`RunFacts` of a run configuration document (missing parts take the defaults)."""
    params = doc.get('parameters') if isinstance(doc.get('parameters'), dict) else {}
    assert isinstance(params, dict)
    rest = params.get('restart_node') if isinstance(params.get('restart_node'), dict) else {}
    act = params.get('actuator_node') if isinstance(params.get('actuator_node'), dict) else {}
    gm = doc.get('ground_motion') if isinstance(doc.get('ground_motion'), dict) else {}
    case = doc.get('case') if isinstance(doc.get('case'), dict) else {}
    assert isinstance(rest, dict) and isinstance(act, dict) and isinstance(gm, dict) and isinstance(case, dict)
    method = str(doc.get('method', ''))
    steps = gm.get('steps', 0)
    return RunFacts(
        run=str(doc.get('run', '')), case=str(case.get('name', '')), method=method, clock=str(doc.get('clock', '')),
        sample_period=_num(rest, 'sample_period', 1e-3), dt=_num(rest, 'dt', 0.01),
        total_steps=int(steps) if isinstance(steps, int) else 0,
        repeat_tolerance=_num(rest, 'repeat_tolerance', math.nan) if method == 'rlt' else math.nan,
        limits={k: _num(act, k, math.nan) for k, _w, _u in LIMITS if k in act},
        actuator_hardware=str(act.get('hardware', '')))


@dataclass(frozen=True)
class PlanFacts:
    """A run's lab-time plan, as the dashboard reads it.

    Attributes:
        test_time_s: The planned test time (s).
        load_samples: The planned samples of every load.
        realtime: Whether the run is paced (then the plan's test time is its lab time).
        progress: ``(test time s, load samples so far)`` when each step's force is out, shape ``(N, 2)``.
    """

    test_time_s: float
    load_samples: int
    realtime: bool
    progress: npt.NDArray[np.float64]

    def left(self, step: int, elapsed: float) -> float:
        """Seconds left once ``step`` forces are out after ``elapsed`` s of wall time (as
        :meth:`rlt_bringup.plan.RunPlan.eta`): the planned test time left in real time, else the elapsed time
        scaled by the load samples left."""
        if step < 1 or not len(self.progress):
            return math.inf
        t, loaded = self.progress[min(step, len(self.progress)) - 1]
        if self.realtime:
            return max(0.0, self.test_time_s - float(t))
        return elapsed * (self.load_samples - loaded) / loaded if loaded else math.inf

    def planned_left(self, step: int) -> float:
        """The planned test time after step ``step`` (s)."""
        if not len(self.progress):
            return math.nan
        if step < 1:
            return self.test_time_s
        return max(0.0, self.test_time_s - float(self.progress[min(step, len(self.progress)) - 1][0]))


def plan_document(test_time_s: float, load_samples: int, realtime: bool,
                  progress: tuple[tuple[float, int], ...]) -> dict[str, Any]:
    """The plan file's content (written by ``rlt run --dashboard``, read by :func:`read_plan`)."""
    return {'format': 'rlt.dashboard_plan', 'format_version': 1, 'test_time_s': float(test_time_s),
            'load_samples': int(load_samples), 'realtime': bool(realtime),
            'progress': [[float(t), int(n)] for t, n in progress]}


def read_plan(path: Path) -> PlanFacts:
    """The plan in ``path``.

    Raises:
        ConfigError: One line naming the file and what is wrong with it.
    """
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(str(path), 'plan_file', f'cannot read ({exc.strerror or exc})') from None
    except ValueError as exc:
        raise ConfigError(str(path), 'plan_file', f'not JSON ({exc})') from None
    if not isinstance(doc, dict) or doc.get('format') != 'rlt.dashboard_plan':
        raise ConfigError(str(path), 'plan_file', 'not a dashboard plan (format rlt.dashboard_plan expected)')
    try:
        prog = np.asarray(doc['progress'], dtype=float).reshape(-1, 2)
        return PlanFacts(float(doc['test_time_s']), int(doc['load_samples']), bool(doc['realtime']), prog)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(str(path), 'plan_file', f'malformed plan ({exc.__class__.__name__}: {exc})') from None
