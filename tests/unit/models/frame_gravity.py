"""A small portal frame with gravity, written as the documented pattern: gravity analysis, loads held
(loadConst -time 0), analysis wiped. The slips of issue 8 are variants of it (``slip_*.py``); every file
defines ``build(ops)`` through ``frame(ops, ...)``. SI units (N, m, s, kg)."""

MASS = 2.0e4        # kg per top node
E = 2.0e11          # Pa
H, L = 3.0, 5.0     # m
P = 1.0e5           # N gravity per top node


def frame(ops, *, mass=True, mass_dofs=(1,), gravity=True, load_const=True, wipe_analysis=True, transient=None,
          interface_node=3, eigen=False, wipe_at_end=False, rotational_mass=False, length=1.0, force=1.0):
    """The frame; ``length`` (m) and ``force`` (N) are the model's units (the kip-in-s variant: 0.0254 m,
    4448.2216152605 N): every value is converted to them here."""
    lu, fu = length, force
    mu, eu = fu / lu, fu / lu**2  # mass (force s^2 / length) and stress units
    ops.model('basic', '-ndm', 2, '-ndf', 3)
    ops.node(1, 0.0, 0.0)
    ops.node(2, L / lu, 0.0)
    ops.node(3, 0.0, H / lu)
    ops.node(4, L / lu, H / lu)
    ops.node(5, L / 2 / lu, H / lu)   # mid-span of the beam: massless
    ops.fix(1, 1, 1, 1)
    ops.fix(2, 1, 1, 1)
    ops.geomTransf('PDelta', 1)
    ops.geomTransf('Linear', 2)
    ops.element('elasticBeamColumn', 1, 1, 3, 0.01 / lu**2, E / eu, 8.0e-5 / lu**4, 1)
    ops.element('elasticBeamColumn', 2, 2, 4, 0.01 / lu**2, E / eu, 8.0e-5 / lu**4, 1)
    ops.element('elasticBeamColumn', 3, 3, 5, 0.02 / lu**2, E / eu, 4.0e-4 / lu**4, 2)
    ops.element('elasticBeamColumn', 4, 5, 4, 0.02 / lu**2, E / eu, 4.0e-4 / lu**4, 2)
    if gravity:
        ops.timeSeries('Linear', 1)
        ops.pattern('Plain', 1, 1)
        ops.load(3, 0.0, -P / fu, 0.0)
        ops.load(4, 0.0, -P / fu, 0.0)
        ops.system('BandGeneral')
        ops.numberer('RCM')
        ops.constraints('Plain')
        ops.test('NormDispIncr', 1e-12, 10)
        ops.algorithm('Newton')
        ops.integrator('LoadControl', 0.1)
        ops.analysis('Static')
        ops.analyze(10)
        if load_const:
            ops.loadConst('-time', 0.0)
        if wipe_analysis:
            ops.wipeAnalysis()
    if mass:
        rot = 1.0e3 / (mu * lu**2)  # kg m^2
        m = [MASS / mu if d in mass_dofs else 0.0 for d in (1, 2)] + [rot if rotational_mass else 0.0]
        ops.mass(3, *m)
        ops.mass(4, *m)
        if rotational_mass:
            ops.mass(5, MASS / 10 / mu, MASS / 10 / mu, rot)
    ops.rayleigh(0.3, 0.0, 0.0, 0.0)
    if transient:
        ops.wipeAnalysis()
        ops.system('BandGeneral')
        ops.numberer('RCM')
        ops.constraints('Plain')
        ops.algorithm('Linear')
        ops.integrator('Newmark', 0.5, 0.25)
        ops.analysis('Transient')
        ops.analyze(*transient)
    if eigen:
        ops.eigen('-fullGenLapack', 2)
    if wipe_at_end:
        ops.wipe()
    return {'interface_node': interface_node, 'interface_dof': 1, 'system': 'BandGeneral'}


def build(ops):
    return frame(ops)
