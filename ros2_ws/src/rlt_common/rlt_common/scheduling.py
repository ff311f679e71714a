"""The Linux scheduling class of every thread of a process (``/proc/<pid>/task``): the dashboard runs in the idle
class while a test runs and is raised back to the normal one once the graph has stopped."""

from __future__ import annotations

import os


def set_policy(pid: int | str, policy: int) -> bool:
    """Give every thread of process ``pid`` (``'self'``: this one) the scheduling ``policy`` (``os.SCHED_*``,
    priority 0). Returns whether any thread took it (False where the process has gone or the class is refused)."""
    try:
        tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except OSError:
        return False
    done = False
    for tid in tids:
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(0))
            done = True
        except OSError:
            pass  # a thread that has just ended, or a class this user may not choose
    return done
