"""Shared pieces of the RTHT-RLT graph.

The modules ``errors``, ``params`` and ``timebase`` are pure Python (no rclpy) and are used by every
package's core; ``qos`` and ``ros`` hold the thin rclpy glue used by the nodes.

Importing this package first (every other package's ``__init__`` does) lets OpenBLAS's worker threads sleep as
soon as their work is done: by default they spin for about 0.1 s (2^28 cycles) after each call. On the 2-core
hosts of a test that spinning took the CPU the nodes' own work needed (the restart node's repeatability check,
``np.dot`` over a cycle's force, left a BLAS thread spinning after every cycle): the paper case's graph ran
38-46 s instead of 28-30 s. The work is split among the same threads either way, so every result is the same
to the bit. It must be set before numpy is first imported; a value in the environment wins.
"""

import os as _os

_os.environ.setdefault('OPENBLAS_THREAD_TIMEOUT', '4')

__version__ = '0.1.0'
