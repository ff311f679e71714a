"""Slip 7. build runs ops.eigen('-fullGenLapack', ...) (as Example1b does), every DOF with mass (central difference)."""

from frame_gravity import frame


def build(ops):
    return frame(ops, mass_dofs=(1, 2), rotational_mass=True, eigen=True)
