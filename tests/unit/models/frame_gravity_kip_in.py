"""The frame of frame_gravity.py written in kip, inch, second (model_units kip-in-s)."""

from frame_gravity import frame


def build(ops):
    return frame(ops, length=0.0254, force=4448.2216152605)
