"""The paper's SDOF frame as an OpenSees model: one lateral DOF, M = 1.62e6 kg, K = 3.2e7 N/m (an elastic
zeroLength spring), C = 2.879e5 N s/m (mass-proportional Rayleigh damping a0 = C/M, exact for one DOF).
The experimental damper acts between node 2 and the ground. Used to check the OpenSees backend against
the project's own SDOF integrators (they agree to rounding)."""

MASS = 1.62e6        # kg
DAMPING = 2.879e5    # N s/m
STIFFNESS = 3.2e7    # N/m


def build(ops):
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(1, 0.0)
    ops.node(2, 0.0)
    ops.fix(1, 1)
    ops.mass(2, MASS)
    ops.uniaxialMaterial('Elastic', 1, STIFFNESS)
    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)
    ops.rayleigh(DAMPING / MASS, 0.0, 0.0, 0.0)
    return {'interface_node': 2, 'interface_dof': 1, 'system': 'FullGeneral'}
