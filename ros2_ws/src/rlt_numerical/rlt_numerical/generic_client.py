"""The server side of OpenSees' ``genericClient`` element (OpenFresco's element-server protocol), pure Python.

A researcher's OpenSees script (Tcl or Python) puts ``element genericClient`` where the specimen sits. At each
step the element sends its trial response over TCP (or UDP) and takes the measured force back. This module holds
what the exchange means for a restart-loading test, with no ROS in it:

* :class:`Setup`: the client's first message (11 ``int32``), its sizes checked;
* :class:`Request` and :func:`answer`: one ``dataSize``-double message each way, the action codes of
  ``GenericClient.cpp`` (setTrialResponse 3, commitState 5, getForce 10, getInitialStiff 12, getTangentStiff 13,
  getDamp 14, getMass 15, DIE 99);
* :class:`ElementMap`: the element's basic DOFs to the actuator's one displacement, and the force back
  (one DOF: ``u = d0``, ``q = R``; two DOFs: ``u = d1 - d0``, ``q = (-R, +R)``), in the script's units;
* :class:`StepTracker`: the step semantics the method needs (one target per step, the step is the trial's time):
  several getForce calls at one time with the same trial displacement are one target (``NewmarkExplicit`` sends
  two per step); a trial displacement that changes within a step (an iterating algorithm) is refused, as is a
  time step other than the case's.

The wire format (facts from OpenSees' sources, ``../shared/reference/generic-client-protocol.md``): native
``int32`` setup, then ``dataSize`` ``float64`` per message, no header; a client message is
``[action, db(nb), vb(nb), ab(nb), t, 0...]``, a force answer ``q(nb)`` in its first entries, a matrix answer
``nb x nb`` column-major.
"""

from __future__ import annotations

import enum
import math
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rlt_common.errors import ProtocolError

#: The setup message: 11 native ints.
SETUP_INTS = 11
SETUP_BYTES = 4 * SETUP_INTS
#: The largest basic vector served (an element of one actuator: one or two DOFs; more only with an explicit map).
MAX_NB = 64
#: The largest message accepted (doubles): a client that asks for more is refused before anything is allocated.
MAX_DATA_SIZE = 1 << 16


class Action(enum.IntEnum):
    """The action codes ``GenericClient`` sends (element 0 of each message)."""

    SET_TRIAL_RESPONSE = 3
    COMMIT_STATE = 5
    GET_FORCE = 10
    GET_INITIAL_STIFF = 12
    GET_TANGENT_STIFF = 13
    GET_DAMP = 14
    GET_MASS = 15
    DIE = 99


#: Actions answered with an nb x nb matrix.
MATRIX_ACTIONS = (Action.GET_INITIAL_STIFF, Action.GET_TANGENT_STIFF, Action.GET_DAMP, Action.GET_MASS)
#: Algorithms and integrators whose steps the method can serve: one trial displacement per step.
FITTING = ('algorithm Linear with integrator NewmarkExplicit, AlphaOS, CentralDifference or another explicit '
           'or operator-splitting scheme')


@dataclass(frozen=True)
class Setup:
    """The client's setup message.

    Attributes:
        nb: Size of the element's basic vector (its DOFs).
        data_size: Doubles per message, each way.
    """

    nb: int
    data_size: int

    @classmethod
    def parse(cls, data: bytes) -> Setup:
        """Read and check the setup message (``SETUP_BYTES`` bytes, native ``int32``).

        Raises:
            ProtocolError: Naming the field that is not what ``genericClient`` sends.
        """
        if len(data) != SETUP_BYTES:
            raise ProtocolError(f'genericClient setup: {len(data)} bytes, expected {SETUP_BYTES} (11 int32)')
        v = struct.unpack(f'={SETUP_INTS}i', data)
        nb = v[0]
        if not 1 <= nb <= MAX_NB:
            raise ProtocolError(f'genericClient setup: trial displacement size {nb}, expected 1..{MAX_NB}')
        named = {1: 'trial velocity size', 2: 'trial acceleration size', 8: 'force size'}
        for i, what in named.items():
            if v[i] != nb:
                raise ProtocolError(f'genericClient setup: {what} {v[i]} differs from the displacement size {nb}')
        if v[3] != 0 or v[4] != 1 or any(v[i] for i in (5, 6, 7, 9)):
            raise ProtocolError(f'genericClient setup: sizes {list(v)} are not those of a genericClient element '
                                '(trial force 0, time 1, the daq sizes 0)')
        least = max(1 + 3 * nb + 1, nb * nb)
        if not least <= v[10] <= MAX_DATA_SIZE:
            raise ProtocolError(f'genericClient setup: dataSize {v[10]}, expected {least}..{MAX_DATA_SIZE} for '
                                f'{nb} DOFs')
        return cls(nb, v[10])

    def pack(self) -> bytes:
        """The setup message a ``genericClient`` of this size sends (for tests and the pre-flight's client)."""
        n = self.nb
        return struct.pack(f'={SETUP_INTS}i', n, n, n, 0, 1, 0, 0, 0, n, 0, self.data_size)

    @property
    def message_bytes(self) -> int:
        """Bytes of every later message."""
        return 8 * self.data_size


@dataclass(frozen=True)
class Request:
    """One client message.

    Attributes:
        action: What the client asks.
        db, vb, ab: The trial displacement, velocity and acceleration, shape ``(nb,)``, in the script's units
            (valid for setTrialResponse only).
        t: The trial's time (s).
    """

    action: Action
    db: np.ndarray
    vb: np.ndarray
    ab: np.ndarray
    t: float

    @classmethod
    def parse(cls, data: bytes, setup: Setup) -> Request:
        """Read one message of ``setup.data_size`` doubles.

        Raises:
            ProtocolError: A short message or an action code that ``genericClient`` does not send.
        """
        if len(data) != setup.message_bytes:
            raise ProtocolError(f'genericClient message: {len(data)} bytes, expected {setup.message_bytes}')
        v = np.frombuffer(data, dtype='=f8')
        code = v[0]
        try:
            if not math.isfinite(code) or code != int(code):
                raise ValueError
            action = Action(int(code))
        except ValueError:
            raise ProtocolError(f'genericClient message: action {code!r} is not one that genericClient sends '
                                f'({", ".join(f"{a.value} {a.name}" for a in Action)})') from None
        n = setup.nb
        return cls(action, v[1:1 + n].copy(), v[1 + n:1 + 2 * n].copy(), v[1 + 2 * n:1 + 3 * n].copy(),
                   float(v[1 + 3 * n]))


def answer(setup: Setup, values: np.ndarray) -> bytes:
    """The server's message: ``values`` (a force ``(nb,)`` or a matrix ``(nb, nb)``, column-major on the wire)
    in the first entries of ``setup.data_size`` doubles."""
    flat = np.asarray(values, dtype=float).ravel(order='F')
    if flat.size not in (setup.nb, setup.nb * setup.nb):
        raise ValueError(f'an answer of {flat.size} values for {setup.nb} DOFs')
    out = np.zeros(setup.data_size)
    out[:flat.size] = flat
    return out.astype('=f8').tobytes()


@dataclass(frozen=True)
class ElementMap:
    """The element's basic DOFs and the actuator's one displacement.

    Attributes:
        nb: The element's basic size: 1 (``u = d0``) or 2 (``u = d1 - d0``, the forces ``(-R, +R)``).
        length: Metres per length unit of the script (``model_units``).
        force: Newtons per force unit of the script.
    """

    nb: int
    length: float = 1.0
    force: float = 1.0

    def __post_init__(self) -> None:
        if self.nb not in (1, 2):
            raise ProtocolError(f'genericClient element with {self.nb} basic DOFs: only one node with one DOF '
                                '(-node n -dof d) or two nodes with one DOF each (-node i j -dof d -dof d) map '
                                'to the actuator')
        if not (self.length > 0 and self.force > 0 and math.isfinite(self.length) and math.isfinite(self.force)):
            raise ValueError(f'unit factors {self.length!r}, {self.force!r}')

    def command(self, db: np.ndarray) -> float:
        """The actuator's displacement (m) for the element's trial displacement ``db`` ``(nb,)`` (script units)."""
        u = float(db[0]) if self.nb == 1 else float(db[1] - db[0])
        return u * self.length

    def forces(self, restoring: float) -> np.ndarray:
        """The element's resisting force ``(nb,)`` (script units) for the specimen's restoring force (N)."""
        r = restoring / self.force
        return np.array([r]) if self.nb == 1 else np.array([-r, r])

    def matrix(self, value: float) -> np.ndarray:
        """An ``(nb, nb)`` matrix of the element for a scalar along the actuator (stiffness N/m, damping N s/m or
        mass kg, in SI), in the script's units: ``[[k]]``, or ``[[k, -k], [-k, k]]``."""
        base = np.array([[1.0]]) if self.nb == 1 else np.array([[1.0, -1.0], [-1.0, 1.0]])
        return base * value


class StepTracker:
    """The step semantics of the script's requests, checked as they come.

    Args:
        dt: The case's time step (s): the trials' times must advance by it.
        rtol: Relative tolerance on dt (the script's times are sums of its dt in floating point).
    """

    def __init__(self, dt: float, rtol: float = 1e-9) -> None:
        if not dt > 0:
            raise ValueError(f'dt {dt!r}')
        self.dt = dt
        self.rtol = rtol
        self.step = 0               # targets so far
        self.time: float | None = None   # the newest target's time (s)
        self.db: np.ndarray | None = None  # the newest target's trial displacement (script units)
        self.committed = 0          # steps the script committed

    def on_get_force(self, t: float, db: np.ndarray) -> bool:
        """A getForce for the trial ``(t, db)``: ``True`` if it is a new target (the next step), ``False`` if it
        repeats the newest one (answered from the same measurement).

        Raises:
            ProtocolError: The trial is not finite, its displacement changed within a step (an iterating
                algorithm), or its time does not advance by the case's dt (naming both).
        """
        if not (math.isfinite(t) and np.all(np.isfinite(db))):
            raise ProtocolError(f'genericClient step {self.step + 1}: trial time {t!r} or displacement '
                                f'{db.tolist()} is not finite')
        if self.time is not None and t == self.time:
            assert self.db is not None
            if np.array_equal(db, self.db):
                return False
            raise ProtocolError(f'genericClient step {self.step}: the trial displacement changed within the step '
                                f'at t = {t!r} s ({self.db.tolist()} -> {db.tolist()}): the script\'s algorithm '
                                f'iterates; restart loading needs one trial per step: {FITTING}')
        last = 0.0 if self.time is None else self.time
        step = t - last
        if not math.isclose(step, self.dt, rel_tol=self.rtol, abs_tol=0.0):
            raise ProtocolError(f'genericClient step {self.step + 1}: the script stepped from t = {last!r} to '
                                f'{t!r} s, dt {step!r} s, but the case\'s dt is {self.dt!r} s')
        self.step += 1
        self.time, self.db = t, db.copy()
        return True

    def on_commit(self) -> None:
        """commitState: the script accepted its step.

        Raises:
            ProtocolError: A commit without a new target since the last one.
        """
        if self.committed >= self.step:
            raise ProtocolError(f'genericClient: commitState at step {self.step} without a getForce of a new trial')
        self.committed = self.step


@dataclass(frozen=True)
class SpecimenMatrices:
    """What the server answers to the script's stiffness, damping and mass requests, along the actuator (SI).

    They matter only to the script's own equation solver. The measured force already holds the specimen's
    damping and inertia, so damping and mass are 0 by default (else the element adds C v and M a again).

    Attributes:
        stiffness: Initial (and tangent) stiffness (N/m).
        damping: Damping (N s/m).
        mass: Mass (kg).
    """

    stiffness: float = 0.0
    damping: float = 0.0
    mass: float = 0.0

    def of(self, action: Action) -> float:
        """The SI value that ``action`` asks for."""
        return {Action.GET_INITIAL_STIFF: self.stiffness, Action.GET_TANGENT_STIFF: self.stiffness,
                Action.GET_DAMP: self.damping, Action.GET_MASS: self.mass}[action]


class Session:
    """One script's connection, served: requests in, answers out, the restoring force from ``measure``.

    Args:
        setup: The client's setup.
        dt: The case's time step (s).
        units: ``(length m, force N)`` per script unit.
        matrices: The answers to the matrix requests (SI).
        measure: ``measure(step, command m, t s) -> restoring force N``: the test's force for a new target.

    The session is a pure state machine: :meth:`handle` takes one message and returns the answer's bytes (or
    ``b''`` where the action has none); :attr:`ended` is set by DIE.
    """

    def __init__(self, setup: Setup, dt: float, units: tuple[float, float], matrices: SpecimenMatrices,
                 measure: Callable[[int, float, float], float]) -> None:
        self.setup = setup
        self.map = ElementMap(setup.nb, *units)
        self.steps = StepTracker(dt)
        self.matrices = matrices
        self.measure = measure
        self.trial: Request | None = None
        self.force = np.zeros(setup.nb)
        self.ended = False
        self.counts: dict[Action, int] = {a: 0 for a in Action}

    def handle(self, data: bytes) -> bytes:
        """Serve one client message (``setup.message_bytes``); the answer, or ``b''``.

        Raises:
            ProtocolError: A bad message, a getForce before any trial, or a step the method cannot serve.
        """
        req = Request.parse(data, self.setup)
        self.counts[req.action] += 1
        if req.action is Action.SET_TRIAL_RESPONSE:
            self.trial = req
            return b''
        if req.action is Action.GET_FORCE:
            if self.trial is None:
                raise ProtocolError('genericClient: getForce before any setTrialResponse')
            if self.steps.on_get_force(self.trial.t, self.trial.db):
                r = self.measure(self.steps.step, self.map.command(self.trial.db), self.trial.t)
                self.force = self.map.forces(r)
            return answer(self.setup, self.force)
        if req.action in MATRIX_ACTIONS:
            # N/m, N s/m and kg all convert by length / force: the script's time unit is the second
            return answer(self.setup, self.map.matrix(self.matrices.of(req.action) * self.map.length / self.map.force))
        if req.action is Action.COMMIT_STATE:
            self.steps.on_commit()
            return b''
        self.ended = True  # DIE
        return b''


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    """``n`` bytes from ``sock`` (b'' if the peer closed first), acknowledging each read at once: the client
    writes two messages in a row without reading, and a delayed ACK would hold the second for ~40 ms."""
    buf = bytearray()
    while len(buf) < n:
        if QUICKACK is not None:
            sock.setsockopt(socket.IPPROTO_TCP, QUICKACK, 1)  # Linux clears it after each ACK: set it again
        chunk = sock.recv(n - len(buf))
        if not chunk:
            return b''
        buf += chunk
    return bytes(buf)


#: ``TCP_QUICKACK`` where the platform has it (Linux).
QUICKACK: int | None = getattr(socket, 'TCP_QUICKACK', None)


def serve_tcp(conn: socket.socket, dt: float, units: tuple[float, float], matrices: SpecimenMatrices,
              measure: Callable[[int, float, float], float],
              on_setup: Callable[[Session], None] | None = None) -> Session:
    """Serve one connected ``genericClient`` over TCP until DIE (the session ends normally); ``on_setup`` is
    given the session once the setup is read.

    Raises:
        ProtocolError: The setup or a message is bad, a step cannot be served, or the script closed the
            connection before DIE in the middle of a step (after a getForce whose step it had not committed).
    """
    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    head = _recv_exact(conn, SETUP_BYTES)
    if not head:
        raise ProtocolError('genericClient: the script closed the connection before its setup message')
    session = Session(Setup.parse(head), dt, units, matrices, measure)
    if on_setup is not None:
        on_setup(session)
    while not session.ended:
        data = _recv_exact(conn, session.setup.message_bytes)
        if not data:
            if session.steps.step > session.steps.committed:
                raise ProtocolError(f'genericClient: the script closed the connection during step '
                                    f'{session.steps.step} (before its commitState)')
            break  # closed at the end of a step: the end of the script
        reply = session.handle(data)
        if reply:
            conn.sendall(reply)
    return session
