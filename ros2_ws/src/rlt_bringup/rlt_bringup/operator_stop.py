"""``rlt stop``: the operator stop of the running test, through ``rlt/stop`` (a controlled abort).

The request is proved with the run's key (``rlt_msgs/srv/Command``): the key named by ``--key-file``, else the one
the run's lock names (a run across hosts: the operator's), else the newest ``params/*.key`` of the run's results
folder (each run of ``rlt run`` writes its own there as it starts). The session is the lock's, or, with a
domain and a key only, the one of the run's authentic statuses.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


def run_key_path(run: dict[str, Any]) -> Path | None:
    """The run key of a live run (its lock's ``key_file``, else the newest ``params/*.key`` of its folder)."""
    if run.get('key_file'):
        return Path(str(run['key_file']))
    keys = sorted(Path(str(run.get('out', ''))).glob('params/*.key'), key=lambda p: p.stat().st_mtime)
    return keys[-1] if keys else None


def operator_stop(timeout: float, out: Path | None, after_step: int = 0, key_file: Path | None = None) -> int:
    """Call ``rlt/stop`` in the graph of the run found on this host (or in ``ROS_DOMAIN_ID``'s domain); with
    ``after_step``, once the test has accepted that step (a planned pause: ``rlt resume`` goes on from it)."""
    import os

    from rlt_bringup.isolation import live_runs
    env = os.environ.get('ROS_DOMAIN_ID', '').strip()
    runs = live_runs()
    if out is not None:
        runs = [r for r in runs if Path(str(r.get('out', ''))).resolve() == out.resolve()]
    session = 0
    if env:
        domain = int(env) if env.isdigit() else -1
        if domain < 0:
            print(f'rlt stop: error: ROS_DOMAIN_ID={env!r} is not a domain number', file=sys.stderr)
            return 2
    elif len(runs) == 1:
        domain = int(runs[0]['domain'])
        session = int(str(runs[0].get('session', '0')), 0)
        key_file = key_file or run_key_path(runs[0])
    elif not runs:
        where = f' writing {out}' if out is not None else ''
        print(f'rlt stop: error: no rlt run{where} is running on this host', file=sys.stderr)
        return 2
    else:
        names = '; '.join(f'domain {r["domain"]}: {r.get("case", "?")} -> {r.get("out", "?")}' for r in runs)
        print(f'rlt stop: error: {len(runs)} runs on this host ({names}): name one with --out DIR', file=sys.stderr)
        return 2
    from rlt_common.errors import RltError
    from rlt_common.graphauth import GraphKey
    try:
        key = GraphKey.from_file(key_file.expanduser()) if key_file is not None else None
    except RltError as exc:
        print(f'rlt stop: error: {exc}', file=sys.stderr)
        return 2
    import rclpy

    from rlt_common import topics
    from rlt_common.ros import CommandClient
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('rlt_stop', context=ctx)
    try:
        if key is not None and not session:
            session = _authentic_session(node, ctx, key, timeout)
        if after_step > 0 and not _await_step(node, ctx, after_step, session, domain, key):
            print(f'rlt stop: error: the test in ROS domain {domain} ended before step {after_step}', file=sys.stderr)
            return 2
        client = CommandClient(node, topics.STOP, key, session, 'rlt stop')
        if not client.wait_for_service(timeout):
            print(f'rlt stop: error: no restart node offers {topics.STOP} in ROS domain {domain} (is a test '
                  'running there?)', file=sys.stderr)
            return 2
        fut, req = client.call_async()
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        ex.spin_until_future_complete(fut, timeout_sec=timeout)
        if not fut.done():
            print('rlt stop: error: the restart node did not answer', file=sys.stderr)
            return 2
        res = fut.result()
        if not client.trusted(req, res):
            print(f'rlt stop: error: the answer on {topics.STOP} in ROS domain {domain} did not come from the run\'s '
                  f'graph (run key {key.fingerprint if key else "?"}): the test may still be running', file=sys.stderr)
            return 2
        print(f'rlt stop: domain {domain}: {res.message}', file=sys.stderr)
        return 0 if res.success else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _authentic_session(node: Any, ctx: Any, key: Any, timeout: float) -> int:
    """The session of the first status in the domain that verifies with ``key`` (0: none within ``timeout``)."""
    import time

    from rclpy.executors import SingleThreadedExecutor

    from rlt_common import qos, topics
    from rlt_common.graphauth import Order, Verdict, session_of
    from rlt_msgs.msg import TestStatus
    name = node.resolve_topic_name(topics.STATUS)
    verifier = key.verifier(name, order=Order.WINDOW)
    found: list[int] = []

    def on_status(data: bytes) -> None:
        if not found and verifier.check(data) is Verdict.OK:
            found.append(int(session_of(data) or 0))
    sub = node.create_subscription(TestStatus, name, on_status, qos.STATUS, raw=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    deadline = time.monotonic() + timeout
    while not found and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    ex.remove_node(node)
    node.destroy_subscription(sub)
    return found[0] if found else 0


def _await_step(node: Any, ctx: Any, step: int, session: int, domain: int, key: Any = None) -> bool:
    """Spin until the run's restart node has published the force of ``step`` (True), or the run has ended."""
    import time

    from rclpy.executors import SingleThreadedExecutor

    from rlt_bringup.isolation import live_runs
    from rlt_common import qos, topics
    from rlt_msgs.msg import RestoringForce
    reached: list[int] = [0]

    def on_force(msg: RestoringForce) -> None:
        if not session or msg.session == session:
            reached[0] = max(reached[0], int(msg.step))
    # the lock-step topic's own profile: joining late, the watcher gets the forces kept for late joiners at once
    # (the writer keeps its last 1000: it never waits for a reader)
    if key is not None and session:
        from rlt_common.ros import SessionFence  # the run's authentic forces only: a forged one stops nothing
        SessionFence(node, session, key).subscription(RestoringForce, topics.RESTORING_FORCE, on_force, qos.LOCKSTEP)
    else:
        node.create_subscription(RestoringForce, topics.RESTORING_FORCE, on_force, qos.LOCKSTEP)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    checked = time.monotonic()
    while reached[0] < step:
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() - checked > 1.0:
            checked = time.monotonic()
            if not any(int(r.get('domain', -1)) == domain for r in live_runs()):
                return False  # the run has released its domain: it ended
    ex.remove_node(node)
    return True
