"""Numerical substructure of the RTHT-RLT graph.

Pure-Python core: :mod:`ground_motion` (records), :mod:`structure` (the paper's SDOF frame, its central
difference integrator and pure-numerical reference), :mod:`models` (linear MDOF models: shear buildings,
matrices from files, lattices), :mod:`integrators` (central difference, CR, alpha-OS for linear models), the
OpenSeesPy backend (:mod:`opensees_ops`: OpenSeesPy in the process and a user's build; :mod:`opensees_setup`:
the interface checks, equations, masses and pre-flight facts; :mod:`opensees_model`: the analysis),
:mod:`substructure` (the model and integrator chosen by the parameters, and the reference of any of them),
:mod:`params` (node parameters). The rclpy node is :mod:`numerical_node`.
"""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
