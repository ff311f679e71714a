"""Template of a model file for ``model: opensees``: copy it, replace the model, keep the shape.

UNITS: N, m, s, kg (SI) unless the case names others with ``numerical_node.model_units`` (``kip-in-s``:
kip, inch, second, mass in kip s^2/in; ``kN-mm-s``: mass in kN s^2/mm). Whatever they are, they must be
consistent within the file; the target and the force are converted to SI at the boundary.

The backend owns the analysis: ``build`` builds the model (and may run a gravity analysis, which it then keeps
as the test's initial state); the backend wipes that analysis, holds its loads, sets the time to 0 and adds
the ground motion, the damper's force and its own transient analysis. Check it with
``rlt model check THIS_FILE.py --case CASE`` before a test.

As it stands: the paper's one-story frame as a spring, a mass and Rayleigh damping (M, K, C), runnable.
"""

MASS = 1.62e6       # kg: the floor mass (on the interface DOF: the damper must act on mass)
STIFFNESS = 3.2e7   # N/m
DAMPING = 2.879e5   # N s/m


def build(ops):
    ops.model('basic', '-ndm', 1, '-ndf', 1)
    ops.node(1, 0.0)                       # ground
    ops.node(2, 0.0)                       # floor
    ops.fix(1, 1)
    ops.mass(2, MASS)                      # nodal mass, in mass units (kg here)
    ops.uniaxialMaterial('Elastic', 1, STIFFNESS)
    ops.element('zeroLength', 1, 1, 2, '-mat', 1, '-dir', 1)
    ops.rayleigh(DAMPING / MASS, 0.0, 0.0, 0.0)  # mass-proportional: C = DAMPING exactly
    # (a gravity analysis would go here: loads, a Static analysis, analyze; the backend takes over after it)
    return {'interface_node': 2,           # where the damper acts (required)
            'interface_dof': 1,            # (required)
            'reference_node': 0,           # its other end: 0 = the ground
            'ground_dof': 1,               # direction of shaking
            'system': 'BandGeneral'}       # OpenSees linear system
