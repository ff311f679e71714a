"""Slip 5. the damper at a massless node (mid-span of the beam)."""

from frame_gravity import frame


def build(ops):
    return frame(ops, interface_node=5)
