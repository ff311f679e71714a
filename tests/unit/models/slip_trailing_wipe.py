"""Slip a trailing ops.wipe(), as a published script ends."""

from frame_gravity import frame


def build(ops):
    return frame(ops, wipe_at_end=True)
