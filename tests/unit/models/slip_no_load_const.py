"""Slip 2. gravity applied without loadConst('-time', 0): the model clock at 1 s, gravity still ramping."""

from frame_gravity import frame


def build(ops):
    return frame(ops, load_const=False)
