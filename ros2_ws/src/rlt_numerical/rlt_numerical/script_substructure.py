"""A researcher's OpenSees script as the numerical substructure, through its ``genericClient`` element.

The script (Tcl through the PyPI ``opensees`` package's interpreter, or OpenSeesPy) drives itself: it integrates
its own model under its own excitation, and at each step its ``genericClient`` asks this server for the force at
its trial. :class:`ScriptSubstructure` turns that inverted control into the lock-step interface of the
integrators (``start() -> d_1``, ``step(R_i) -> d_{i+1}``, ``finish(R_N)``): a server thread answers the script,
and each new target waits, in that thread, for the force the test measures for it.

The script finds the server's port in the environment variable ``RLT_GENERIC_CLIENT_PORT`` (and its address in
``RLT_GENERIC_CLIENT_HOST``); the server listens before the script starts, because OpenSees connects at the
``element genericClient`` command itself and goes on without an error when nobody listens. The script's stdout and
stderr go to a log file; if it dies, its last lines are in the error.
"""

from __future__ import annotations

import contextlib
import os
import queue
import socket
import subprocess
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rlt_common.errors import ModelError, ProtocolError
from rlt_numerical.generic_client import Session, SpecimenMatrices, serve_tcp

PORT_ENV = 'RLT_GENERIC_CLIENT_PORT'
HOST_ENV = 'RLT_GENERIC_CLIENT_HOST'


@dataclass(frozen=True)
class ScriptConfig:
    """How to run the script and serve it.

    Attributes:
        command: The script's command line, e.g. ``(python, -m, opensees, frame.tcl)``.
        cwd: Its working folder.
        log: The file its stdout and stderr go to.
        dt: The case's time step (s).
        total_steps: The test's steps N: the script must ask for that many targets.
        units: ``(m, N)`` per length and force unit of the script.
        matrices: Answers to the stiffness, damping and mass requests (SI).
        host: The address to listen on (loopback unless the case names one).
        connect_timeout: How long the script may take to connect (s).
    """

    command: tuple[str, ...]
    cwd: Path
    log: Path
    dt: float
    total_steps: int
    units: tuple[float, float] = (1.0, 1.0)
    matrices: SpecimenMatrices = SpecimenMatrices()
    host: str = '127.0.0.1'
    connect_timeout: float = 60.0


class ScriptSubstructure:
    """The script's model behind the integrators' lock-step interface.

    Attributes:
        total_steps: N.
        i: The step whose force is awaited.
        target_velocity: The element's trial velocity along the actuator at the last target (m/s).
    """

    name = 'generic_client'

    def __init__(self, cfg: ScriptConfig) -> None:
        self.cfg = cfg
        self.dt = cfg.dt
        self.total_steps = cfg.total_steps
        self.i = 0
        self.target_velocity = 0.0
        self.session: Session | None = None
        self._targets: queue.Queue[tuple[int, float, float] | BaseException | None] = queue.Queue()
        self._forces: queue.Queue[float | None] = queue.Queue()
        self._proc: subprocess.Popen[bytes] | None = None
        self._thread: threading.Thread | None = None
        self._srv: socket.socket | None = None

    # --- the lock-step interface -------------------------------------------------------------------------
    def start(self) -> float:
        """Listen, start the script, and return its first target d_1 (m).

        Raises:
            ModelError: The script could not start, died, or did not connect within ``connect_timeout``.
            ProtocolError: Its setup or first step cannot be served (one line naming it).
        """
        if self.i != 0:
            raise ModelError('start() called twice')
        cfg = self.cfg
        self._srv = socket.create_server((cfg.host, 0))
        port = self._srv.getsockname()[1]
        cfg.log.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, PORT_ENV: str(port), HOST_ENV: cfg.host}
        try:
            with cfg.log.open('wb') as log:
                self._proc = subprocess.Popen(list(cfg.command), cwd=cfg.cwd, env=env, stdout=log,
                                              stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        except OSError as exc:
            self._srv.close()
            raise ModelError(f'the script {" ".join(cfg.command)!r} could not start: {exc.strerror or exc}') from exc
        self._thread = threading.Thread(target=self._serve, name='rlt-generic-client', daemon=True)
        self._thread.start()
        self.i = 1
        return self._next()

    def step(self, force: float) -> float:
        """Give R_i for the pending target and return d_{i+1} (m)."""
        self._give(force)
        self.i += 1
        return self._next()

    def finish(self, force: float) -> None:
        """Give R_N and wait for the script to end (DIE, or its connection closed at the end of a step)."""
        self._give(force)
        self.i += 1
        try:
            item = self._targets.get(timeout=max(self.cfg.connect_timeout, 10.0))
        except queue.Empty:
            raise ModelError(f'the script neither ended nor asked for another step within '
                             f'{max(self.cfg.connect_timeout, 10.0):g} s after the last force{self._tail()}') from None
        if isinstance(item, BaseException):
            raise item
        if item is not None:
            raise ModelError(f'the script asked for step {item[0]}, beyond the test\'s {self.total_steps} steps')
        # its analysis is done: it may still write its own results (after its DIE), so it ends by itself
        assert self._proc is not None
        try:
            code = self._proc.wait(timeout=max(self.cfg.connect_timeout, 10.0))
        except subprocess.TimeoutExpired:
            raise ModelError(f'the script did not exit within {max(self.cfg.connect_timeout, 10.0):g} s after its '
                             f'last step{self._tail()}') from None
        if code != 0:
            raise ModelError(f'the script exited with code {code} after its last step{self._tail()}')

    def close(self) -> None:
        """End the script (if it still runs) and the server; safe to call twice."""
        self._forces.put(None)
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._srv is not None:
            self._srv.close()

    def __enter__(self) -> ScriptSubstructure:
        return self

    def __exit__(self, *exc: object) -> None:
        # a refused or abandoned script must not be left waiting: OpenSees' client does not notice a closed
        # connection and keeps on waiting for the answer
        self.close()

    def describe(self) -> dict[str, object]:
        """Facts for the run record."""
        s = self.session
        return {'integrator': self.name, 'dt_s': self.dt, 'command': list(self.cfg.command),
                'element_dofs': s.setup.nb if s else None,
                'requests': {a.name: n for a, n in s.counts.items()} if s else {}}

    # --- the server thread --------------------------------------------------------------------------------
    def _measure(self, step: int, u: float, t: float) -> float:
        if step > self.total_steps:
            raise ProtocolError(f'genericClient: the script asked for step {step}, beyond the test\'s '
                                f'{self.total_steps} steps (its analysis is longer than the case\'s duration)')
        assert self.session is not None and self.session.trial is not None
        self.target_velocity = self.session.map.command(self.session.trial.vb)
        self._targets.put((step, u, t))
        force = self._forces.get()
        if force is None:
            raise ProtocolError('genericClient: the test ended')
        return force

    def _serve(self) -> None:
        assert self._srv is not None
        try:
            self._srv.settimeout(self.cfg.connect_timeout)
            try:
                conn, _peer = self._srv.accept()
            except TimeoutError:
                raise ModelError(f'the script did not connect to its genericClient server within '
                                 f'{self.cfg.connect_timeout:g} s{self._tail()}') from None
            self._srv.close()  # one script: a second connection is refused
            with conn:
                serve_tcp(conn, self.dt, self.cfg.units, self.cfg.matrices, self._measure, on_setup=self._on_setup)
            self._targets.put(None)
        except BaseException as exc:  # noqa: BLE001 - handed to the lock-step caller
            self._targets.put(exc)

    def _on_setup(self, session: Session) -> None:
        self.session = session

    def _next(self) -> float:
        while True:
            try:
                item = self._targets.get(timeout=0.2)
                break
            except queue.Empty:
                if self._proc is not None and self._proc.poll() is not None and self._targets.empty():
                    time.sleep(0.2)  # its last message may still be on its way to the server thread
                    if self._targets.empty():
                        raise ModelError(f'the script exited with code {self._proc.returncode} at step '
                                         f'{self.i}{self._tail()}') from None
        if isinstance(item, BaseException):
            raise item
        if item is None:
            raise ModelError(f'the script ended after {self.i - 1} of the test\'s {self.total_steps} steps'
                             f'{self._tail()}')
        step, u, _t = item
        if step != self.i:
            raise ProtocolError(f'genericClient: the script asked for step {step}, expected {self.i}')
        return u

    def _give(self, force: float) -> None:
        import math
        if not math.isfinite(force):
            raise ModelError(f'restoring force at step {self.i} is not finite: {force!r}')
        self._forces.put(float(force))

    def _tail(self, lines: int = 3) -> str:
        with contextlib.suppress(OSError):
            text = self.cfg.log.read_text(errors='replace').strip().splitlines()
            if text:
                return f' (its last output: {" | ".join(t.strip() for t in text[-lines:])})'
        return ''


def script_command(command: Sequence[str]) -> tuple[str, ...]:
    """A case's script command, checked: a non-empty list of non-empty strings."""
    cmd = tuple(str(c) for c in command)
    if not cmd or not all(cmd):
        raise ValueError(f'a script command needs a program and its arguments, got {list(command)!r}')
    return cmd
