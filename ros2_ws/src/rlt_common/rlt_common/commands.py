"""The graph's command services, ``rlt/start`` and ``rlt/stop`` (``rlt_msgs/srv/Command``; rclpy glue around
:mod:`rlt_common.commandauth`): a server that acts on proved requests only, and a requester that proves its own and
checks the answer."""

# mypy: disallow-untyped-calls=False, warn-return-any=False
# (rclpy glue, as rlt_common.ledger)

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from rlt_common.commandauth import CommandGuard, CommandSigner, command_guard, command_signer
from rlt_common.graphauth import GraphKey, Verdict
from rlt_common.ledger import SessionFence
from rlt_msgs.srv import Command

__all__ = ['CommandClient', 'command_service']


def command_service(fence: SessionFence, service: str, handler: Callable[[str], tuple[bool, str]]) -> Any:
    """A command service (``rlt_msgs/srv/Command``: ``rlt/start``, ``rlt/stop``) whose ``handler(requester)``,
    returning ``(success, message)``, runs for a request proved with the run key only
    (:class:`rlt_common.commandauth.CommandGuard`; without a key, for any). A refused request is answered
    ``success = False`` with the reason, counted with the topics' refusals and logged the first time."""
    node = fence.node
    name = node.resolve_service_name(service)
    guard: CommandGuard | None = None
    if fence.key is not None:
        guard = command_guard(fence.key, name, fence.session)
        fence.verifiers[name] = guard
    logger = node.get_logger()

    def serve(request: Any, response: Any) -> Any:
        if guard is not None:
            verdict = guard.check(request.session, request.nonce, request.stamp, request.requester,
                                  bytes(request.auth_tag), time.time())
            if verdict is not Verdict.OK:
                if guard.counts[verdict] == 1:
                    logger.warning(f'refused a {verdict.value} request on {name} from '
                                   f'{request.requester!r}: it did not prove this run\'s key; such requests are '
                                   'counted and never acted on')
                response.success = False
                response.message = (f'refused ({verdict.value}): a request must carry a fresh proof with this '
                                    "run's key (rlt stop, the dashboard)")
                response.auth_tag = list(guard.answer(request.nonce, False, response.message))
                return response
        response.success, response.message = handler(str(request.requester))
        if guard is not None:
            response.auth_tag = list(guard.answer(request.nonce, response.success, response.message))
        return response
    return node.create_service(Command, service, serve)


class CommandClient:
    """A requester of one command service (``rlt_msgs/srv/Command``), proving each request with the run key.

    Args:
        node: The requesting node.
        service: ``rlt/start`` or ``rlt/stop``.
        key: The run key (``None``: requests go unproved, for a graph without one).
        session: The run's session.
        requester: Who asks, for the server's log.
    """

    def __init__(self, node: Node, service: str, key: GraphKey | None, session: int, requester: str) -> None:
        self.client = node.create_client(Command, service)
        self.requester = requester
        self.session = int(session)
        self._key = key
        self._signer: CommandSigner | None = None
        self._name = node.resolve_service_name(service)

    def _signer_for(self, session: int) -> CommandSigner | None:
        if self._key is None:
            return None
        if self._signer is None or self._signer.session != session:
            self._signer = command_signer(self._key, self._name, session, self.requester)
        return self._signer

    def service_is_ready(self) -> bool:
        return bool(self.client.service_is_ready())

    def wait_for_service(self, timeout: float) -> bool:
        return bool(self.client.wait_for_service(timeout_sec=timeout))

    def request(self, session: int | None = None, now: float | None = None) -> Any:
        """A request, proved at wall-clock time ``now`` (default: now; s) for ``session`` (default the client's)."""
        now = time.time() if now is None else now
        sid = self.session if session is None else int(session)
        req = Command.Request()
        req.session, req.requester = sid, self.requester
        signer = self._signer_for(sid)
        if signer is not None:
            req.nonce, req.stamp, tag = signer.sign(now)
            req.auth_tag = list(tag)
        else:
            req.stamp = now
        return req

    def call_async(self, session: int | None = None) -> tuple[Any, Any]:
        """``(future, request)`` of a new request."""
        req = self.request(session)
        return self.client.call_async(req), req

    def trusted(self, request: Any, response: Any) -> bool:
        """Whether ``response`` to ``request`` came from the run's graph (always, without a key)."""
        signer = self._signer_for(int(request.session))
        return signer is None or signer.answer_ok(int(request.nonce), bool(response.success), str(response.message),
                                                  bytes(response.auth_tag))
