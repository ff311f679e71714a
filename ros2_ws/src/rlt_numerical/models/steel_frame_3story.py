"""A nonlinear 3-story, one-bay steel moment frame (OpenSees, 2-D): displacement-based beam-columns with
fibre wide-flange sections of Steel02 (Giuffre-Menegotto-Pinto with isotropic hardening off), the floor
masses lumped at the beam-column joints (horizontal DOFs of a floor tied: rigid floor diaphragm), Rayleigh
damping of 2 % at modes 1 and 3 on the initial stiffness. The experimental damper acts in the first story:
between the first-floor joint and the ground.

No gravity loads and no P-Delta (a demonstration of nonlinear response under the hybrid coupling, not a
design check). Under El Centro scaled to 3 m/s^2 the first-story column bases reach 1.6 times the yield
strain (first mode 1.0 s).
Use the alpha_os integrator: rotational and vertical DOFs carry no mass.
"""

E = 2.0e11               # Pa
FY = 345.0e6             # Pa
B_HARDEN = 0.01          # -, strain-hardening ratio
BAY = 6.0                # m
HEIGHTS = (4.0, 3.5, 3.5)  # m, story heights from the ground up
FLOOR_MASS = 6.0e4       # kg per floor
# Wide-flange sections (m): depth, flange width, flange thickness, web thickness.
COLUMN = (0.356, 0.368, 0.018, 0.011)   # about W14x90
BEAM = (0.603, 0.179, 0.015, 0.011)     # about W24x62
N_FIBRES_FLANGE, N_FIBRES_WEB = 4, 8
INTEGRATION_POINTS = 5
ELEMENTS_PER_MEMBER = 1  # elements along each column and beam (a finer mesh: bench/slow_model.py's heavy frame)
DAMPING_RATIO = 0.02


def wide_flange(ops, tag: int, mat: int, d: float, bf: float, tf: float, tw: float) -> None:
    """A fibre section of a wide-flange shape bent about its strong axis (local y along the depth)."""
    hw = d / 2 - tf
    ops.section('Fiber', tag)
    ops.patch('rect', mat, N_FIBRES_FLANGE, 1, hw, -bf / 2, d / 2, bf / 2)
    ops.patch('rect', mat, N_FIBRES_FLANGE, 1, -d / 2, -bf / 2, -hw, bf / 2)
    ops.patch('rect', mat, N_FIBRES_WEB, 1, -hw, -tw / 2, hw, tw / 2)


def build(ops):
    ops.model('basic', '-ndm', 2, '-ndf', 3)
    y = [0.0]
    for h in HEIGHTS:
        y.append(y[-1] + h)
    for floor, yy in enumerate(y):
        ops.node(10 * floor + 1, 0.0, yy)
        ops.node(10 * floor + 2, BAY, yy)
    ops.fix(1, 1, 1, 1)
    ops.fix(2, 1, 1, 1)
    for floor in range(1, len(y)):
        ops.equalDOF(10 * floor + 1, 10 * floor + 2, 1)
        ops.mass(10 * floor + 1, FLOOR_MASS / 2, 0.0, 0.0)
        ops.mass(10 * floor + 2, FLOOR_MASS / 2, 0.0, 0.0)
    ops.uniaxialMaterial('Steel02', 1, FY, E, B_HARDEN, 18.0, 0.925, 0.15)
    wide_flange(ops, 1, 1, *COLUMN)
    wide_flange(ops, 2, 1, *BEAM)
    ops.beamIntegration('Lobatto', 1, 1, INTEGRATION_POINTS)
    ops.beamIntegration('Lobatto', 2, 2, INTEGRATION_POINTS)
    ops.geomTransf('Linear', 1)
    tag = 1
    inner = 1000  # tags of the nodes inside members (a finer mesh)

    def member(i: int, j: int, xi: tuple[float, float], xj: tuple[float, float], transf: int, integ: int) -> None:
        nonlocal tag, inner
        chain = [i]
        for k in range(1, ELEMENTS_PER_MEMBER):
            f = k / ELEMENTS_PER_MEMBER
            ops.node(inner, xi[0] + f * (xj[0] - xi[0]), xi[1] + f * (xj[1] - xi[1]))
            chain.append(inner)
            inner += 1
        chain.append(j)
        for a, b in zip(chain[:-1], chain[1:]):
            ops.element('dispBeamColumn', tag, a, b, transf, integ)
            tag += 1

    for floor in range(1, len(y)):
        for col, x in ((1, 0.0), (2, BAY)):
            member(10 * (floor - 1) + col, 10 * floor + col, (x, y[floor - 1]), (x, y[floor]), 1, 1)
        member(10 * floor + 1, 10 * floor + 2, (0.0, y[floor]), (BAY, y[floor]), 1, 2)
    w2 = ops.eigen('-fullGenLapack', 3)
    w1, w3 = w2[0] ** 0.5, w2[2] ** 0.5
    a0 = 2 * DAMPING_RATIO * w1 * w3 / (w1 + w3)
    a1 = 2 * DAMPING_RATIO / (w1 + w3)
    ops.rayleigh(a0, 0.0, a1, 0.0)  # initial-stiffness proportional: constant C, one factorisation
    return {'interface_node': 11, 'interface_dof': 1, 'system': 'BandGeneral'}
