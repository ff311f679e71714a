"""The steps a running test has accepted, heard live on its ROS domain: one line per new step on stdout.

``python progress_probe.py DOMAIN [AT SIGNAL PID TIMES]`` subscribes, best effort, to the restart node's forces
(the lock-step topic) and prints each new highest step as it hears it, until its stdin closes; then it leaves the
domain cleanly (its own Fast DDS files go with it). Best effort, so that the probe never holds back the graph's
reliable writers. With ``AT SIGNAL PID TIMES``, once step ``AT`` is heard it sends ``SIGNAL`` to ``PID`` (to the
process group ``-PID`` when negative) ``TIMES`` times, 0.3 s apart, and prints ``fired STEP``: the stimulus
comes from this process, at once, not from a test process whose threads may be busy elsewhere.

A test runs it as a process of its own, not inside the pytest worker: a participant in the worker would keep its
shared-memory port files in use for the rest of the worker's life, where the kill matrix's /dev/shm check sees them.
"""

from __future__ import annotations

import select
import sys


def main(argv: list[str]) -> int:
    """Print the highest step heard (one line per new one) until stdin closes. Args: ``DOMAIN [AT SIG PID N]``."""
    if len(argv) not in (1, 5) or not all(a.lstrip('-').isdigit() for a in argv):
        print(f'progress_probe: error: DOMAIN [AT SIGNAL PID TIMES] (integers) expected, got {argv!r}', file=sys.stderr)
        return 2
    import os
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from rlt_common import topics
    from rlt_msgs.msg import RestoringForce

    at, sig, pid, times = (int(a) for a in argv[1:]) if len(argv) == 5 else (0, 0, 0, 0)
    best = [0]
    fired = [not times]

    def on_force(msg: RestoringForce) -> None:
        if msg.step > best[0]:
            best[0] = int(msg.step)
            if not fired[0] and best[0] >= at:
                fired[0] = True
                for k in range(times):
                    if k:
                        time.sleep(0.3)
                    try:
                        os.killpg(-pid, sig) if pid < 0 else os.kill(pid, sig)
                    except ProcessLookupError:
                        break
                print(f'fired {best[0]}', flush=True)
            print(best[0], flush=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(argv[0]))
    node = rclpy.create_node('progress_probe', context=ctx)
    try:
        node.create_subscription(RestoringForce, topics.RESTORING_FORCE, on_force,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        while True:
            ex.spin_once(timeout_sec=0.01)
            ready, _, _ = select.select([sys.stdin], [], [], 0)
            if ready and not sys.stdin.buffer.read1(4096):
                return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
