"""Slip 3. the model's own analysis('Transient') / analyze(10, 0.02) kept: its clock at 0.2 s."""

from frame_gravity import frame


def build(ops):
    return frame(ops, transient=(10, 0.02))
