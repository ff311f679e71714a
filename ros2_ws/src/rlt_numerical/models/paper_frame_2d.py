"""A refined model of the paper's frame: a 2-D one-bay, one-story steel portal frame (OpenSees, elastic
beam-columns) whose first mode has the paper's M = 1.62e6 kg and K = 3.2e7 N/m (omega_1 = 4.444 rad/s,
T_1 = 1.414 s) and damping C = 2.879e5 N s/m.

Columns fixed at the base, height H; a stiff beam of span L; the floor mass lumped at the two top nodes
(horizontal DOFs tied by equalDOF: an axially rigid floor); vertical and rotational DOFs massless (use the
alpha_os integrator: central difference needs mass on every DOF). The column inertia is chosen so that the
lateral stiffness of the frame with flexible beam-column joints equals K exactly::

    K = 24 E Ic / H^3 * (6 rho + 1) / (6 rho + 4),   rho = (Ib / L) / (Ic / H)

(slope-deflection for axially rigid members, fixed bases). Mass-proportional damping a0 = C / M gives the
mode exactly C. The damper acts between the top-left node and the ground.
"""

MASS = 1.62e6        # kg, floor mass
STIFFNESS = 3.2e7    # N/m, lateral stiffness
DAMPING = 2.879e5    # N s/m
H = 3.5              # m, story height
L = 6.0              # m, bay width
E = 2.0e11           # Pa
RHO = 10.0           # beam-to-column stiffness ratio (Ib/L)/(Ic/H)
AREA = 1.0e3         # m^2 (axially near-rigid members: the first mode within 1e-7 of sqrt(K/M))


def column_inertia() -> float:
    """Ic (m^4) giving the lateral stiffness STIFFNESS."""
    return STIFFNESS * H**3 / (24.0 * E) * (6.0 * RHO + 4.0) / (6.0 * RHO + 1.0)


def build(ops):
    ic = column_inertia()
    ib = RHO * ic * L / H
    ops.model('basic', '-ndm', 2, '-ndf', 3)
    ops.node(1, 0.0, 0.0)
    ops.node(2, L, 0.0)
    ops.node(3, 0.0, H)
    ops.node(4, L, H)
    ops.fix(1, 1, 1, 1)
    ops.fix(2, 1, 1, 1)
    ops.equalDOF(3, 4, 1)
    ops.mass(3, MASS / 2, 0.0, 0.0)
    ops.mass(4, MASS / 2, 0.0, 0.0)
    ops.geomTransf('Linear', 1)
    ops.element('elasticBeamColumn', 1, 1, 3, AREA, E, ic, 1)
    ops.element('elasticBeamColumn', 2, 2, 4, AREA, E, ic, 1)
    ops.element('elasticBeamColumn', 3, 3, 4, AREA, E, ib, 1)
    ops.rayleigh(DAMPING / MASS, 0.0, 0.0, 0.0)
    return {'interface_node': 3, 'interface_dof': 1, 'system': 'BandGeneral'}
