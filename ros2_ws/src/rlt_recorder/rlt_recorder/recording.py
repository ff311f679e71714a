"""Writing one rosbag2 bag of a run (pure Python: ``rosbags``, no rclpy).

A :class:`Recording` owns one bag. Topics are added as they are discovered, with the QoS their publishers
offer; serialized CDR messages are written untouched. Message types are resolved from ROS 2 Jazzy's
standard types built into ``rosbags`` and, for any other package (``rlt_msgs`` first of all), from that
package's own ``.msg`` files, so the bag's embedded definitions are exactly the ones the nodes were built
from.

Besides the messages, the bag's ``custom_data`` (rosbag2 metadata) holds:

* ``rlt.run_config``: the run's full configuration as JSON (see ``rlt_bringup.provenance``);
* ``rlt.recording``: the loss account -- per topic, what the publishing nodes announced they published
  (``rlt_msgs/PublicationCount``) against what the bag holds -- and how the recording stopped.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from rosbags.interfaces import Nodetype, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rlt_common.errors import BagError
from rlt_common.graphauth import Verifier, refusals
from rlt_recorder.mcap_storage import CheckedWriter

#: rosbag2 metadata version written: the one ROS 2 Jazzy's rosbag2 (0.26) writes and reads.
BAG_VERSION: Final = 9
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
#: Topic whose messages announce what each node published.
PUBLICATION_COUNT_TYPE = 'rlt_msgs/msg/PublicationCount'
_INFINITE = QosTime(2147483647, 4294967295)  # rmw's "infinite" duration, as rosbag2 writes it

#: Finds ``<share>/<package>/msg/<Name>.msg`` for a type ``package/msg/Name``, or ``None``.
MsgFileFinder = Callable[[str], Path | None]


def _names(desc: tuple[Any, Any]) -> list[str]:
    """Message type names a parsed field description refers to (nested through arrays and sequences)."""
    kind, detail = desc
    if kind == Nodetype.NAME:
        return [detail]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _names(detail[0])
    return []


def qos_from_mapping(q: Mapping[str, Any]) -> Qos:
    """A ``rosbags`` QoS from plain values (rmw numbering; durations in ns, ``None`` = infinite).

    Args:
        q: Keys ``history``, ``depth``, ``reliability``, ``durability``, ``liveliness``, ``deadline_ns``,
            ``lifespan_ns``, ``liveliness_lease_duration_ns``.
    """
    def t(ns: int | None) -> QosTime:
        if ns is None or ns <= 0 or ns >= 2**62:
            return _INFINITE if ns is None or ns >= 2**62 else QosTime(0, 0)
        return QosTime(int(ns // 1_000_000_000), int(ns % 1_000_000_000))
    return Qos(QosHistory(int(q.get('history', 1))), int(q.get('depth', 0)),
               QosReliability(int(q.get('reliability', 1))), QosDurability(int(q.get('durability', 2))),
               t(q.get('deadline_ns')), t(q.get('lifespan_ns')), QosLiveliness(int(q.get('liveliness', 1))),
               t(q.get('liveliness_lease_duration_ns')), False)


@dataclass
class TopicAccount:
    """Per-topic loss account.

    Attributes:
        msgtype: ``package/msg/Name``.
        recorded: Messages written to the bag.
        published: Messages the publishing nodes announced, summed over nodes; ``None`` if none announced.
        publishers: Nodes that announced a count for this topic.
    """

    msgtype: str
    recorded: int = 0
    published: int | None = None
    publishers: list[str] = field(default_factory=list)

    @property
    def lost(self) -> int | None:
        return None if self.published is None else self.published - self.recorded


class Recording:
    """One bag being written.

    Args:
        path: Bag directory to create (must not exist).
        storage: ``mcap`` (default of ROS 2 Jazzy) or ``sqlite3``.
        find_msg_file: Locates a package's ``.msg`` file, for types not built into ``rosbags``.

    Raises:
        BagError: If the path exists, the storage is unknown, or the bag cannot be created.
    """

    def __init__(self, path: Path, storage: str = 'mcap', find_msg_file: MsgFileFinder | None = None) -> None:
        if storage not in STORAGES:
            raise BagError(str(path), f'unknown storage {storage!r} (known: {", ".join(STORAGES)})')
        self.path = Path(path)
        if self.path.exists():
            raise BagError(str(self.path), 'exists already; a bag is never overwritten')
        self.storage = storage
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self._find = find_msg_file
        self._writer = CheckedWriter(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer.open()
        except OSError as exc:
            raise BagError(str(self.path), f'cannot create the bag ({exc.strerror or exc})') from exc
        self._conn: dict[str, Any] = {}
        self.accounts: dict[str, TopicAccount] = {}
        self.skipped: dict[str, str] = {}
        self.announcements: dict[str, dict[str, int]] = {}
        self.incomplete_announcements: list[str] = []
        self.custom: dict[str, str] = {}
        self.foreign: dict[str, int] = {}  # messages of another session, per topic, dropped by the recorder
        self.dropped_by_nodes: dict[str, dict[str, int]] = {}  # what each node announced it dropped
        # graph authentication: the recorder's check of each topic (what it refused), what each node announced
        self.verifiers: dict[str, Verifier] = {}
        self.refused_by_nodes: dict[str, dict[str, dict[str, int]]] = {}
        self.authenticated_nodes: dict[str, bool] = {}
        self.failed = ''  # why writing stopped (a write error); nothing more is written then
        self.closed = False

    # -- types ------------------------------------------------------------------------------------------
    def _register(self, msgtype: str, seen: set[str] | None = None) -> None:
        """Make ``msgtype`` and the types it uses known to the typestore, from their ``.msg`` files."""
        if msgtype in self.typestore.fielddefs:
            return
        seen = seen if seen is not None else set()
        if msgtype in seen:
            return
        seen.add(msgtype)
        path = self._find(msgtype) if self._find else None
        if path is None:
            raise BagError(msgtype, 'unknown message type: not a ROS 2 Jazzy standard type and no .msg file found')
        types = get_types_from_msg(path.read_text(), msgtype)
        for _consts, fields in types.values():
            for _name, desc in fields:
                for dep in _names(desc):
                    self._register(dep, seen)
        self.typestore.register(types)

    # -- topics and messages ------------------------------------------------------------------------------
    def has_topic(self, topic: str) -> bool:
        return topic in self._conn or topic in self.skipped

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Mapping[str, Any]] = ()) -> bool:
        """Start recording ``topic``.

        Args:
            topic: Fully qualified name.
            msgtype: ``package/msg/Name``.
            offered_qos: QoS of each publisher (see :func:`qos_from_mapping`), stored in the bag's metadata.

        Returns:
            True if added; False if its type cannot be resolved (the reason is kept in :attr:`skipped`).
        """
        if topic in self._conn:
            return True
        try:
            self._register(msgtype)
        except BagError as exc:
            self.skipped[topic] = str(exc)
            return False
        self._conn[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore, offered_qos_profiles=[qos_from_mapping(q) for q in offered_qos])
        self.accounts[topic] = TopicAccount(msgtype)
        return True

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialized (CDR) message received at ``timestamp_ns`` (ns since the epoch).

        Raises:
            BagError: On a write error (no space left, an I/O error): the recording has failed
                (:attr:`failed` says why) and writes nothing more; what was written stays readable.
        """
        if self.failed:
            raise BagError(str(self.path), self.failed)
        try:
            self._writer.write(self._conn[topic], timestamp_ns, data)
        except (OSError, sqlite3.Error) as exc:
            self.failed = _os_problem(exc, self._storage_file())
            raise BagError(str(self.path), self.failed) from exc
        acc = self.accounts[topic]
        acc.recorded += 1
        if acc.msgtype == PUBLICATION_COUNT_TYPE:
            self._note_announcement(data)

    def _note_announcement(self, data: bytes) -> None:
        msg: Any = self.typestore.deserialize_cdr(data, PUBLICATION_COUNT_TYPE)
        self.announcements[msg.node] = {t: int(c) for t, c in zip(msg.topics, msg.counts)}
        dropped = {t: int(c) for t, c in zip(getattr(msg, 'dropped_topics', ()), getattr(msg, 'dropped_counts', ()))}
        if dropped:
            self.dropped_by_nodes[msg.node] = dropped
        self.authenticated_nodes[msg.node] = bool(getattr(msg, 'authenticated', False))
        refused = {t: {'unauthenticated': int(u), 'replayed': int(r)} for t, u, r in zip(
            getattr(msg, 'refused_topics', ()), getattr(msg, 'refused_unauthenticated', ()),
            getattr(msg, 'refused_replayed', ()))}
        if refused:
            self.refused_by_nodes[msg.node] = refused
        if not msg.complete:
            self.incomplete_announcements.append(msg.node)

    # -- accounting and closing ---------------------------------------------------------------------------
    def account(self) -> dict[str, Any]:
        """The loss account: per topic recorded vs announced, and overall verdict.

        ``lossless`` is true when every topic some node announced holds exactly the announced number of
        messages (best-effort topics, e.g. ``/clock``, are reported but do not count against it: their QoS
        allows loss by design). The counts decide: a node that could not confirm every reader's
        acknowledgement (a reader was killed, and stays matched until its lease ends) is listed in
        ``incomplete_announcements``, but the bag holding every message it announced is no loss.
        """
        for acc in self.accounts.values():
            acc.published, acc.publishers = None, []
        for node, counts in self.announcements.items():
            for topic, n in counts.items():
                known = self.accounts.get(topic)
                acc = known if known is not None else self.accounts.setdefault(topic, TopicAccount('?'))
                acc.published = (acc.published or 0) + n
                acc.publishers.append(node)
        topics: dict[str, dict[str, Any]] = {
            t: {'type': a.msgtype, 'recorded': a.recorded, 'published': a.published, 'lost': a.lost,
                'publishers': sorted(a.publishers), 'best_effort': t in self._best_effort()}
            for t, a in sorted(self.accounts.items())}
        # Announced but never subscribed: the recorder never saw a publisher of it in the graph (its QoS is
        # unknown, so it counts as reliable: all of it is lost).
        never = sorted(t for t, a in self.accounts.items() if a.msgtype == '?' and a.published)
        checked = [v for v in topics.values() if v['published'] is not None and not v['best_effort']]
        lost = sum(max(0, v['lost']) for v in checked)
        unexpected = sum(max(0, -v['lost']) for v in checked)  # more than announced: an unknown publisher
        return {'topics': topics, 'nodes_announced': sorted(self.announcements),
                'incomplete_announcements': sorted(self.incomplete_announcements),
                'skipped_topics': dict(self.skipped), 'lost_messages': lost, 'never_subscribed': never,
                'unexpected_messages': unexpected,
                'foreign_messages': dict(sorted(self.foreign.items())),
                'dropped_by_nodes': {n: dict(sorted(d.items())) for n, d in sorted(self.dropped_by_nodes.items())},
                'refused_messages': refusals(self.verifiers),
                'refused_by_nodes': {n: dict(sorted(d.items())) for n, d in sorted(self.refused_by_nodes.items())},
                'authenticated_nodes': dict(sorted(self.authenticated_nodes.items())),
                'write_error': self.failed,
                'lossless': bool(self.announcements) and lost == 0,
                'messages': sum(a.recorded for a in self.accounts.values())}

    def owed_topics(self) -> set[str]:
        """Reliable topics on which the bag holds fewer messages than the nodes have announced so far."""
        published: dict[str, int] = {}
        for counts in self.announcements.values():
            for topic, n in counts.items():
                published[topic] = published.get(topic, 0) + n
        best_effort = self._best_effort()
        return {t for t, n in published.items()
                if t not in best_effort and t in self.accounts and self.accounts[t].recorded < n}

    def _best_effort(self) -> set[str]:
        out = set()
        for topic, conn in self._conn.items():
            qos = conn.ext.offered_qos_profiles
            if qos and all(q.reliability == QosReliability.BEST_EFFORT for q in qos):
                out.add(topic)
        return out

    def set_custom(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry of the bag's metadata (written at :meth:`close`)."""
        self.custom[key] = value

    def close(self, stopped_by: str) -> dict[str, Any]:
        """Write the loss account and custom data, close the storage and write ``metadata.yaml``.

        Args:
            stopped_by: How the recording ended (``test ended``, ``SIGINT``, ``SIGTERM``, ...).

        Returns:
            The loss account (also stored as ``rlt.recording``).
        """
        acc = self.account()
        acc['stopped_by'] = stopped_by
        acc['storage'] = self.storage
        if not self.closed:
            self.closed = True
            for k, v in self.custom.items():
                self._writer.set_custom_data(k, v)
            self._writer.set_custom_data('rlt.recording', json.dumps(acc, sort_keys=True))
            try:
                self._writer.close()
            except (OSError, sqlite3.Error) as exc:
                self._writer.abort()
                self.failed = self.failed or _os_problem(exc, self._storage_file())
                raise BagError(str(self.path), f'{self.failed}; the bag was left without its summary and '
                               'metadata.yaml: it is read up to its last intact chunk') from exc
        return acc

    def _storage_file(self) -> Path:
        storage = getattr(self._writer, 'storage', None)
        return Path(getattr(storage, 'path', self.path))


def summary_line(acc: Mapping[str, Any]) -> str:
    """One line for the log: messages, topics, and the loss verdict."""
    n_topics = len(acc['topics'])
    if not acc['nodes_announced']:
        verdict = 'no node announced its publications: loss not checked'
    elif acc['lossless']:
        verdict = f'no loss on the topics announced by {len(acc["nodes_announced"])} nodes'
    else:
        bad = [f'{t} {v["recorded"]}/{v["published"]}' for t, v in acc['topics'].items()
               if v['published'] is not None and v['lost'] and not v['best_effort']]
        verdict = f'LOSS: {acc["lost_messages"]} messages ({", ".join(bad) or "incomplete announcements"})'
    be = [f'{t} {v["recorded"]}/{v["published"]}' for t, v in acc['topics'].items()
          if v['best_effort'] and v['published'] is not None and v['lost']]
    extra = f'; best effort by design: {", ".join(be)}' if be else ''
    return f'recorded {acc["messages"]} messages on {n_topics} topics; {verdict}{extra}'


def _os_problem(exc: BaseException, path: Path) -> str:
    """``no space left on device writing /x/rlt.mcap`` from an OSError (or sqlite3's error)."""
    strerror = getattr(exc, 'strerror', None)
    what = strerror.lower() if strerror else str(exc) or type(exc).__name__
    return f'{what} writing {getattr(exc, "filename", None) or path}'
