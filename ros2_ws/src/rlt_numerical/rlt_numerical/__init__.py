"""Numerical substructure of the RTHT-RLT graph.

Pure-Python core: :mod:`ground_motion` (records), :mod:`structure` (the paper's SDOF frame, its central
difference integrator and pure-numerical reference), :mod:`models` (linear MDOF models: shear buildings,
matrices from files, lattices), :mod:`integrators` (central difference, CR, alpha-OS for linear models),
:mod:`opensees_model` (the OpenSeesPy backend), :mod:`substructure` (the model and integrator chosen by the
parameters, and the reference of any of them), :mod:`params` (node parameters).
The rclpy node is :mod:`numerical_node`.
"""
