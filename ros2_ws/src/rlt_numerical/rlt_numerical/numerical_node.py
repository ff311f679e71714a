"""``numerical_node``: the numerical substructure as a ROS 2 node.

Publishes one loading target per integration step on ``rlt/target`` and waits for that step's restoring
force on ``rlt/restoring_force`` before computing the next (lock-step). Publishes its state per step on
``rlt/numerical_state`` and its status on ``rlt/status``.

Clock: ``accelerated`` stamps targets in test time (the force's stamp plus the emulated delay) without
sleeping; ``realtime`` spends the emulated delay as wall time.
"""

from __future__ import annotations

import time
from pathlib import Path

from rclpy.node import Node
from rclpy.task import Future

from rlt_common import qos, topics
from rlt_common.convert import from_time, to_time
from rlt_common.errors import ResumeError, RltError
from rlt_common.modes import ClockMode
from rlt_common.resume import ResumePoint
from rlt_common.ros import (
    Heartbeats,
    PublicationLedger,
    StatusReporter,
    command_service,
    declare_parameters,
    run_key,
    run_node,
)
from rlt_msgs.msg import LoadingTarget, NumericalState, RestoringForce, TestStatus
from rlt_numerical.ground_motion import load_ground_motion
from rlt_numerical.params import PARAMETERS, NumericalParams
from rlt_numerical.substructure import describe, make_integrator, replay_to

NODE_NAME = 'numerical_node'


class NumericalNode(Node):
    """Numerical substructure node.

    Raises (from the constructor):
        RltError: On a bad parameter or ground-motion file (one-line message).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = p = NumericalParams.from_values(declare_parameters(self, PARAMETERS))
        self.gm = load_ground_motion(p.ground_motion_file, units=p.ground_motion_units.value, dt=p.dt,
                                     target_pga=p.target_pga, duration=p.duration)
        # The model (sdof, shear building, matrices, OpenSees) and its integrator; the rest is model-blind.
        # OpenSees' own output goes to this node's log, line by line, never into a one-line error.
        self.cd = make_integrator(p, self.gm.acceleration, source=NODE_NAME,
                                  on_output=lambda line: self.get_logger().warning(f'opensees: {line}'))
        self.substructure = describe(self.cd)
        for note in self.substructure.get('build_notes', []):
            self.get_logger().info(f'model: {note}')
        for warning in self.substructure.get('warnings', []):
            self.get_logger().warning(f'model: {warning}')
        self.total = self.cd.total_steps
        # A resumed test (rlt resume): re-integrated with the recorded forces once it is released.
        self.resume = ResumePoint.read(Path(p.resume_file)) if p.resume_file else None
        if self.resume is not None and self.resume.total_steps != self.total:
            raise ResumeError(p.resume_file, f'a point of a {self.resume.total_steps}-step test; this model and record '
                              f'make {self.total} steps')
        self.realtime = p.clock is ClockMode.REALTIME
        self.done: Future = Future()
        self.exit_code = 0
        self._started = False
        self._start_requested = not p.wait_for_start
        self._t_wall0 = time.monotonic()
        self._t_test0 = 0.0
        self._stopping = ''
        self.session = p.session
        self._slowest: float | None = None  # the longest step's computation so far (s)

        self.ledger = PublicationLedger(self, p.session, p.recorded, run_key(self, p.key_file))
        self.status = StatusReporter(self, '', p.clock, self.ledger)
        self.pub_target = self.ledger.publisher(LoadingTarget, topics.TARGET, qos.LOCKSTEP)
        self.pub_state = self.ledger.publisher(NumericalState, topics.NUMERICAL_STATE, qos.RECORD)
        self.sub_force = self.ledger.subscription(RestoringForce, topics.RESTORING_FORCE, self._on_force, qos.LOCKSTEP)
        self.srv_start = command_service(self.ledger.fence, topics.START, self._on_start)
        self.sub_status = self.ledger.subscription(TestStatus, topics.STATUS, self._on_status, qos.STATUS)
        self._timer = self.create_timer(0.02, self._poll_start)
        # From a thread of its own; a step whose model holds the GIL announces its silence first (_compute).
        self.heartbeats = Heartbeats(self, lambda: self.status.state, ('restart_node',), p.heartbeat_period,
                                     p.heartbeat_timeout, self._on_peer_lost, fence=self.ledger.fence)
        self.status.publish(TestStatus.STATE_STARTING, total_steps=self.total,
                            message=f'{self.total} steps of {p.dt} s, PGA {self.gm.pga:.4g} m/s^2, '
                                    f'record {self.gm.source}, model {p.model} ({self.substructure.get("dofs", "?")} '
                                    f'DOFs), integrator {p.integrator}')
        self.get_logger().info(f'{self.total} steps, dt {p.dt} s, PGA {self.gm.pga:.4g} m/s^2 from {self.gm.source}; '
                               f'substructure {self.substructure}')

    # -- start ------------------------------------------------------------------------------------
    def _on_start(self, requester: str) -> tuple[bool, str]:
        """The start service (``rlt/start``), for a request proved with the run key: ``(accepted, answer)``."""
        if self._started:
            return False, 'already started'
        self._start_requested = True
        self.get_logger().info(f'start requested by {requester or "?"}')
        return True, 'starting once the restart node is connected'

    def _poll_start(self) -> None:
        if self._started or self.done.done():
            self._timer.cancel()
            return
        connected = (self.pub_target.get_subscription_count() > 0 and self.sub_force.get_publisher_count() > 0)
        if connected and self.status.state == TestStatus.STATE_STARTING:
            self.status.publish(TestStatus.STATE_READY, total_steps=self.total, message='connected')
        if connected and self._start_requested:
            self._started = True
            self._timer.cancel()
            self._t_wall0 = time.monotonic()
            if self.resume is None:
                self.status.publish(TestStatus.STATE_RUNNING, total_steps=self.total, message='started')
                self._compute(lambda: self.cd.start(), t_force=0.0, timed=False)
                return
            r = self.resume
            self.status.publish(TestStatus.STATE_RUNNING, step=r.step, total_steps=self.total,
                                message=f'resumed after step {r.step}')
            self._compute(lambda: replay_to(self.cd, r.forces, r.targets, self.p.resume_file), r.force_time,
                          timed=False)
        elif time.monotonic() - self._t_wall0 > self.p.peer_timeout:
            self._finish(False, f'restart node did not connect within peer_timeout = {self.p.peer_timeout} s')

    def _on_status(self, msg: TestStatus) -> None:
        if msg.state != TestStatus.STATE_ABORTED:
            return
        if msg.source == 'restart_node' and self._started:
            self._finish(False, f'restart_node aborted: {msg.message}')
        elif msg.source in ('restart_node', 'rlt_monitor') and not self._started:
            self._finish(False, f'{msg.source} aborted before the test started: {msg.message}')

    def _on_peer_lost(self, peer: str, silence: float) -> None:
        if self._started:
            self._finish(False, self.heartbeats.lost_text(peer, silence))

    def request_stop(self, reason: str) -> None:
        """Controlled stop (a signal, the supervisor's death): ABORTED with ``reason``; the restart node then
        returns the specimen to rest. The node ends whatever ``exit_on_finish`` says."""
        self._stopping = reason
        if self.done.done():
            return
        if self.status.state >= TestStatus.STATE_FINISHED:
            self.done.set_result(False)  # it had ended already (exit_on_finish false): just exit
            return
        self._finish(False, reason if self._started else f'{reason} before the test started')

    def stop_timeout(self) -> float:
        """Upper bound of :meth:`request_stop` (s): it ends at once."""
        return 5.0

    def exit_now(self, reason: str) -> None:
        """Exit without waiting (nothing to return to rest here)."""
        self._stopping = self._stopping or reason

    def destroy_node(self) -> None:
        """Stopped (Ctrl-C) during a test: say ABORTED first, so the restart node stops the specimen now."""
        if self._started and not self.done.done() and self.context.ok():
            self._finish(False, 'numerical_node stopped (interrupted)')
            self.status.wait_acked(1.0)
        self.heartbeats.stop()
        super().destroy_node()

    # -- lock-step --------------------------------------------------------------------------------
    def _on_force(self, msg: RestoringForce) -> None:
        if not self._started or self.done.done():
            return
        expected = self.cd.i
        if msg.step != expected:
            self._finish(False, f'restoring force for step {msg.step} arrived, expected step {expected}')
            return
        t_force = from_time(msg.header.stamp)
        try:
            if msg.step < self.total:
                self._compute(lambda: self.cd.step(msg.force), t_force)
            else:
                self._publish_state(self.cd.finish(msg.force), t_force)
                self._finish(True, f'all {self.total} steps computed')
        except RltError as exc:
            self._finish(False, str(exc))

    def _compute(self, fn, t_force: float, timed: bool = True) -> None:
        # The step may hold the GIL (OpenSeesPy does) and so silence the heartbeat thread: announce how long,
        # from experience (until a step has been timed: step_timeout; the start, which computes d_1 from rest,
        # says nothing about a step), unless the steps so far are far shorter than a beat.
        p = self.p
        busy = p.step_timeout if self._slowest is None else min(p.step_timeout, max(1.0, 3.0 * self._slowest))
        announce = busy > 0 and (self._slowest is None or self._slowest > p.heartbeat_period)
        if announce:
            self.heartbeats.busy(busy)
        t0 = time.perf_counter()
        try:
            d_next = fn()
        except RltError as exc:
            self._finish(False, str(exc))
            return
        finally:
            if announce:
                self.heartbeats.busy(0.0)
        compute = time.perf_counter() - t0
        if timed:
            self._slowest = max(compute, self._slowest or 0.0)
        delay = self.p.compute_delay
        if self.realtime and delay > compute:
            time.sleep(delay - compute)  # the emulated slow model really takes this long
        step = self.cd.i
        if self.cd.last_state is not None:
            self._publish_state(self.cd.last_state, t_force)
        if self.realtime:
            t_avail = time.monotonic() - self._t_wall0
        else:
            # Test time the step took: the emulated delay, or the real computation when that is longer.
            t_avail = t_force + (max(delay, compute) if self.p.delay_includes_compute else delay)
        msg = LoadingTarget()
        msg.session = self.session
        msg.header.stamp = to_time(t_avail)
        msg.step, msg.total_steps = step, self.total
        msg.step_time = step * self.p.dt
        msg.displacement = d_next
        msg.compute_time = compute
        msg.emulated_delay = delay
        self.pub_target.publish(msg)

    def _publish_state(self, state: tuple, t: float) -> None:
        i, d, v, a, ag, r = state
        msg = NumericalState()
        msg.session = self.session
        msg.header.stamp = to_time(t)
        msg.step, msg.step_time = i, i * self.p.dt
        msg.displacement, msg.velocity, msg.acceleration = d, v, a
        msg.ground_acceleration, msg.restoring_force = ag, r
        self.pub_state.publish(msg)

    def _finish(self, ok: bool, message: str) -> None:
        if self.done.done():
            return
        state = TestStatus.STATE_FINISHED if ok else TestStatus.STATE_ABORTED
        self.status.publish(state, step=self.cd.i, total_steps=self.total, message=message)
        (self.get_logger().info if ok else self.get_logger().error)(message)
        self.exit_code = 0 if ok else 1
        self.heartbeats.stop()  # the last one says how it ended
        if self.p.exit_on_finish or self._stopping:
            self.done.set_result(ok)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rlt_numerical numerical_node``."""
    return run_node(NumericalNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
