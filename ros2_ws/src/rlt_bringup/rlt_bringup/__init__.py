"""Bring-up of the RTHT-RLT graph: case files, the offline runner, the multi-process graph runner and the
``rlt`` command line."""

__version__ = '0.1.0'
