"""``rlt model check MODEL.py [--case CASE]``: a researcher's pre-flight of an OpenSees model, without ROS.

It builds the model as the numerical node would (``build(ops)``, then the backend takes over the analysis)
and prints what the test will use: nodes, DOFs, masses, the interface and its mass, the lowest modes with
their participating mass, the state ``build`` left (model time, loads held, the interface's d_0), the
central-difference limit for the case's dt, the damper rule with the case's damper, and every note and
warning. OpenSees' own output is printed on lines of its own (``opensees: ...``). Exit code 0 when the model
would run, 2 when it would be refused (each error one line naming the node, DOF and value).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, TextIO

from rlt_common.errors import RltError

#: The case whose dt, record, integrator and damper are used when none is given.
DEFAULT_CASE = 'paper-simulation'


def _mass(kg: float) -> str:
    return f'{kg / 1000:.6g} t' if kg >= 1000 else f'{kg:.6g} kg'


def model_check(model: Path | str, case: str | None = None, units: str | None = None,
                out: TextIO = sys.stdout) -> int:
    """Run the pre-flight of ``model`` with ``case``'s numerical parameters and damper; print the report.

    Args:
        model: The model file (``build(ops)``; a path or a ``package://`` URI).
        case: A shipped case name or a case file (default :data:`DEFAULT_CASE`): its dt, record, integrator,
            ``model_units`` and actuator damper.
        units: The model file's units, overriding the case's ``model_units``.

    Returns:
        0 if the model would run, 2 if it would be refused.

    Raises:
        RltError: A bad case or model file, one line.
    """
    from rlt_bringup.case import load_case
    from rlt_numerical.opensees_model import OpenSeesIntegrator
    from rlt_numerical.preflight import Level, check_damper, damper_ratio, expected_peak_velocity
    from rlt_numerical.units import Units

    c = load_case(case or DEFAULT_CASE)
    raw = c.nodes.get('numerical_node', {})
    from rlt_actuator_sim.params import ActuatorParams
    from rlt_numerical.params import ModelKind, NumericalParams
    num = NumericalParams.validated(raw, f'{c.path}: nodes.numerical_node')
    act = ActuatorParams.validated(c.nodes.get('actuator_node', {}), f'{c.path}: nodes.actuator_node')
    u = Units.parse(units, '--units') if units is not None else num.model_units
    from rlt_numerical.ground_motion import load_ground_motion
    gm = load_ground_motion(num.ground_motion_file, units=num.ground_motion_units.value, dt=num.dt,
                            target_pga=num.target_pga, duration=num.duration, base_dir=c.path.parent)
    integrator = num.integrator.value if num.model is ModelKind.OPENSEES else 'alpha_os'
    lines: list[str] = []
    from rlt_numerical.ground_motion import resolve_path
    integ = OpenSeesIntegrator(resolve_path(str(model), Path.cwd()), integrator, num.dt, gm.acceleration,
                               alpha=num.alpha, units=u, on_output=lines.append, strict=False)
    f = integ.facts
    w = out.write
    fu, lu, mu = u.names
    w(f'model: {f.source} (units {u.value}; case {c.name}: dt {num.dt:g} s, integrator {integrator}, record '
      f'{gm.source} at PGA {gm.pga:.4g} m/s^2)\n')
    w(f'  nodes {f.nodes}, free DOFs {f.dofs} ({f.massive_dofs} with mass); total mass in DOF {integ.ground_dof}: '
      f'{_mass(f.total_mass)} ({f.total_mass / u.mass:.6g} {mu})'
      + ('; element masses (not nodal)' if f.element_mass else '') + '\n')
    ref = ('the ground' if f.reference is None else
           f'node {f.reference[0]} DOF {f.reference[1]}, mass {_mass(f.reference_mass or 0.0)}')
    w(f'  interface: node {f.interface[0]} DOF {f.interface[1]}, mass {_mass(f.interface_mass)}; the damper\'s other '
      f'end: {ref}\n')
    if len(f.periods):
        modes = ', '.join(f'T{k + 1} = {t:.4g} s' + (f' ({100 * p:.1f} % of the mass)' if p == p else '')
                          for k, (t, p) in enumerate(zip(f.periods, f.participation)))
        w(f'  modes: {modes}\n')
    else:
        w('  modes: none (no eigen solution: no mass?)\n')
    w(f'  after build: model time {f.build_time:.6g} s (set to 0 for the test); loads held constant: '
      f'{", ".join(f"pattern {p}" for p in f.loads_held) or "none"}; interface d_0 = {f.initial_interface:.6g} m\n')
    if f.build_commands:
        w(f'  build ran: {"; ".join(f.build_commands)}\n')
    if f.dt_limit is not None:
        verdict = 'stable' if num.dt < f.dt_limit else 'UNSTABLE: use alpha_os'
        w(f'  central difference: dt limit {f.dt_limit:.6g} s (dt {num.dt:g} s: {verdict})\n')
    v, how = expected_peak_velocity(f, gm.acceleration, num.dt)
    rule = check_damper(f, num.dt, act.damper_coefficient, act.damper_exponent, v, how)
    ratio = damper_ratio(f, num.dt, act.damper_coefficient, act.damper_exponent, v)
    if ratio is not None:
        w(f'  damper rule: dt c_eff / m = {ratio[0]:.3g} (limit 2; damper c = '
          f'{act.damper_coefficient:g}, exponent {act.damper_exponent:g}, at {v:.3g} m/s from the {how})\n')
    findings = list(integ.findings) + ([rule] if rule is not None else [])
    for note in f.notes:
        w(f'  note: {note}\n')
    for fd in findings:
        w(f'  {fd.level.value}: {fd.key}: {fd.message}\n')
    for line in lines:
        w(f'  opensees: {line}\n')
    errors = [fd for fd in findings if fd.level is Level.ERROR]
    warnings = [fd for fd in findings if fd.level is Level.WARNING]
    w(f'rlt model check: {len(errors)} errors, {len(warnings)} warnings: '
      + ('refused (exit 2)\n' if errors else 'would run\n'))
    return 2 if errors else 0


def main(args: Any) -> int:
    """``rlt model check`` from parsed arguments (``model``, ``case``, ``units``)."""
    try:
        return model_check(args.model, args.case, args.units)
    except RltError as exc:
        print(f'rlt model check: error: {exc}', file=sys.stderr)
        return 2
