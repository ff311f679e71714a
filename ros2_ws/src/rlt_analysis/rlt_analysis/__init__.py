"""Post-test analysis: metrics of a test against a reference, and the pure-numerical reference itself."""

import rlt_common  # noqa: F401 - first, before numpy loads: it lets OpenBLAS's idle threads sleep
