"""Live dashboard of the RTHT-RLT graph in the browser, and the same views of a recorded test."""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
