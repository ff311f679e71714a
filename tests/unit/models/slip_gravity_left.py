"""Slip 1. the gravity analysis left in place (no wipeAnalysis), as RCFrameGravity.py is published."""

from frame_gravity import frame


def build(ops):
    return frame(ops, wipe_analysis=False)
