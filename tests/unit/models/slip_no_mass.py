"""Slip 4. no mass at all (the masses live in another file of the published example)."""

from frame_gravity import frame


def build(ops):
    return frame(ops, mass=False)
