"""OpenSees Example 3.1 / 3.3: the reinforced-concrete one-bay, one-story portal frame, with its gravity load,
in its published units (kip, inch, second): run it with ``model_units: kip-in-s`` (case ``rc-frame-kip-in``).

Provenance: OpenSees, ``EXAMPLES/ExamplePython/Example3.1.py`` (the model and its gravity analysis) and
``Example3.3.py`` (the masses and damping of its earthquake analysis), written by Andreas Schellenberg, June
2017, in the OpenSees repository (https://github.com/OpenSees/OpenSees); the same model is OpenSeesPy's
``RCFrameGravity.py`` + ``RCFrameEarthquake.py``. Redistributed under the OpenSees licence:

    Copyright @ 1999,2000 The Regents of the University of California. All Rights Reserved.
    Permission to use, copy, modify, and distribute this software and its documentation for educational,
    research and non-profit purposes, without fee, and without a written agreement is hereby granted,
    provided that the above copyright notice, this paragraph and the following three paragraphs appear in
    all copies. [The three paragraphs: commercial licensing from the University of California; the software
    supplied "as is"; no liability of the University of California for any damages.] The full text is
    OpenSees' COPYRIGHT file.

Adapted as little as possible (docs/numerical_models.md, "Bringing in a published model", step by step):

1. the commands are wrapped in ``build(ops)`` and called on ``ops`` (the published file does
   ``from opensees import *``); ``wipe()``, ``defaultUnits``, ``printModel`` and the recorders are left out
   (the backend wipes; the bag records);
2. the gravity analysis is kept as published (``Static``, ``LoadControl 0.1``, ``analyze(10)``,
   ``loadConst -time 0``): the backend takes the state it leaves as the test's initial state;
3. the masses ``m = P / g`` and the Rayleigh damping of Example 3.3 are added after gravity, as there; ``g`` is
   386.4 in/s^2 (Example 3.3 uses ``g`` without defining it);
4. Example 3.3's own transient analysis, its ground motion and its eigen calls are left out: the backend owns
   the analysis and the case gives the record;
5. ``build`` returns where the damper acts: node 3 (top left), DOF 1, against the ground.

``build(ops, elastic=True)`` replaces the fibre columns by elastic ones of the gross section (E of the beam):
the linear variant the tests compare with an independent OpenSees analysis.
"""

G = 386.4  # in/s^2


def build(ops, elastic=False):
    # create ModelBuilder (with two-dimensions and 3 DOF/node)
    ops.model('basic', '-ndm', 2, '-ndf', 3)

    # Create nodes
    width = 360.0
    height = 144.0
    ops.node(1, 0.0, 0.0)
    ops.node(2, width, 0.0)
    ops.node(3, 0.0, height)
    ops.node(4, width, height)
    ops.fix(1, 1, 1, 1)
    ops.fix(2, 1, 1, 1)

    # Define materials for nonlinear columns
    # Core concrete (confined)            tag  f'c    ec0    f'cu   ecu
    ops.uniaxialMaterial('Concrete01', 1, -6.0, -0.004, -5.0, -0.014)
    # Cover concrete (unconfined)
    ops.uniaxialMaterial('Concrete01', 2, -5.0, -0.002, -0.0, -0.006)
    # Reinforcing steel
    fy = 60.0      # Yield stress
    E = 30000.0    # Young's modulus
    ops.uniaxialMaterial('Steel01', 3, fy, E, 0.01)

    # Define cross-section for nonlinear columns
    colWidth = 15.0
    colDepth = 24.0
    cover = 1.5
    As = 0.60      # area of no. 7 bars
    y1 = colDepth / 2.0
    z1 = colWidth / 2.0
    ops.section('Fiber', 1)
    ops.patch('rect', 1, 10, 1, cover - y1, cover - z1, y1 - cover, z1 - cover)
    ops.patch('rect', 2, 10, 1, -y1, z1 - cover, y1, z1)
    ops.patch('rect', 2, 10, 1, -y1, -z1, y1, cover - z1)
    ops.patch('rect', 2, 2, 1, -y1, cover - z1, cover - y1, z1 - cover)
    ops.patch('rect', 2, 2, 1, y1 - cover, cover - z1, y1, z1 - cover)
    ops.layer('straight', 3, 3, As, y1 - cover, z1 - cover, y1 - cover, cover - z1)
    ops.layer('straight', 3, 2, As, 0.0, z1 - cover, 0.0, cover - z1)
    ops.layer('straight', 3, 3, As, cover - y1, z1 - cover, cover - y1, cover - z1)
    np = 5  # number of integration points along length of element
    ops.beamIntegration('Lobatto', 1, 1, np)

    # Define column elements
    ops.geomTransf('PDelta', 1)
    if elastic:  # (not in the example) the gross section with the beam's E
        ops.element('elasticBeamColumn', 1, 1, 3, colWidth * colDepth, 4030.0, colWidth * colDepth**3 / 12.0, 1)
        ops.element('elasticBeamColumn', 2, 2, 4, colWidth * colDepth, 4030.0, colWidth * colDepth**3 / 12.0, 1)
    else:
        eleType = 'forceBeamColumn'
        ops.element(eleType, 1, 1, 3, 1, 1)
        ops.element(eleType, 2, 2, 4, 1, 1)

    # Define beam element
    ops.geomTransf('Linear', 2)
    ops.element('elasticBeamColumn', 3, 3, 4, 360.0, 4030.0, 8640.0, 2)

    # Define gravity loads
    P = 180.0      # 10% of axial capacity of columns
    ops.timeSeries('Linear', 1)
    ops.pattern('Plain', 1, 1, '-fact', 1.0)
    ops.load(3, 0.0, -P, 0.0)
    ops.load(4, 0.0, -P, 0.0)

    # Gravity analysis, as published
    ops.system('BandGeneral')
    ops.numberer('RCM')
    ops.constraints('Transformation')
    ops.test('NormDispIncr', 1.0e-12, 10, 3)
    ops.algorithm('Newton')
    ops.integrator('LoadControl', 0.1)
    ops.analysis('Static')
    ops.analyze(10)
    ops.loadConst('-time', 0.0)

    # Example 3.3: mass in terms of the axial load on the columns, and Rayleigh damping
    m = P / G
    ops.mass(3, m, m, 0.0)
    ops.mass(4, m, m, 0.0)
    ops.rayleigh(0.0, 0.0, 0.0, 0.000625)

    return {'interface_node': 3, 'interface_dof': 1, 'system': 'BandGeneral'}
