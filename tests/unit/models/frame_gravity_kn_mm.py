"""The frame of frame_gravity.py written in kN, mm, second (model_units kN-mm-s)."""

from frame_gravity import frame


def build(ops):
    return frame(ops, length=1e-3, force=1e3)
