"""Bring-up of the RTHT-RLT graph: case files, the offline runner, the multi-process graph runner and the
``rlt`` command line."""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep

__version__ = '0.1.0'
