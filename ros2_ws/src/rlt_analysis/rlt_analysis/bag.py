"""Reading rosbag2 bags of the graph (pure Python: ``rosbags``, and :mod:`rlt_analysis.mcap_read`).

An mcap bag is read chunk by chunk, every chunk checked against its CRC, whether or not the recorder closed
it: damaged parts are skipped and listed, a file cut short is read to its last intact chunk, and
:attr:`BagSource.truncated` and :attr:`BagSource.integrity` say what was lost. A sqlite3 bag is read with
``rosbags``. Message types come from the definitions embedded in the bag, so no ROS installation is needed.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml

from rlt_common.errors import BagError

_SEP = '=' * 80
#: Typestores by the set of definitions they were made for (see :meth:`BagSource._typestore`).
_TYPESTORES: dict[tuple, tuple[Any, set[str]]] = {}


def read_metadata(bag: Path) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of a bag's ``metadata.yaml``; ``None`` if the bag was not closed.

    Raises:
        BagError: If the file exists but is not rosbag2 metadata (not text, not YAML, not the layout
            rosbag2 writes), naming the file and what is wrong.
    """
    meta = Path(bag) / 'metadata.yaml'
    if not meta.is_file():
        return None
    try:
        text = meta.read_bytes().decode('utf-8')
    except OSError as exc:
        raise BagError(str(meta), f'cannot read ({exc.strerror or exc})') from None
    except UnicodeDecodeError as exc:
        raise BagError(str(meta), f'not rosbag2 metadata (not text: byte {exc.start} is not UTF-8)') from None
    try:
        doc = yaml.load(text, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        raise BagError(str(meta), f'not rosbag2 metadata (invalid YAML: {exc.__class__.__name__})') from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise BagError(str(meta), f'not rosbag2 metadata (invalid YAML value: {exc.__class__.__name__})') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(str(meta), 'not rosbag2 metadata (no rosbag2_bagfile_information mapping)')
    return _checked_metadata(info, str(meta))


def _checked_metadata(info: dict[str, Any], where: str) -> dict[str, Any]:
    """The metadata fields this package reads, checked for type (a damaged file is refused here, in one
    line, rather than failing later with a stray exception)."""
    def bad(key: str, want: str) -> BagError:
        return BagError(where, f'not rosbag2 metadata ({key} is not {want})')
    storage = info.get('storage_identifier', '')
    if not isinstance(storage, str):
        raise bad('storage_identifier', 'a string')
    custom = info.get('custom_data') or {}
    if not isinstance(custom, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in custom.items()):
        raise bad('custom_data', 'a mapping of strings')
    topics = info.get('topics_with_message_count') or []
    if not isinstance(topics, list):
        raise bad('topics_with_message_count', 'a list')
    checked = []
    for k, t in enumerate(topics):
        meta = t.get('topic_metadata') if isinstance(t, dict) else None
        count = t.get('message_count') if isinstance(t, dict) else None
        if (not isinstance(meta, dict) or not isinstance(meta.get('name'), str) or not isinstance(meta.get('type'), str)
                or isinstance(count, bool) or not isinstance(count, int) or count < 0):
            raise bad(f'topics_with_message_count[{k}]', 'a topic with its name, type and message count')
        checked.append({'topic_metadata': {'name': meta['name'], 'type': meta['type']}, 'message_count': count})
    files = info.get('relative_file_paths') or []
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise bad('relative_file_paths', 'a list of file names')
    out = dict(info)
    out.update({'storage_identifier': storage, 'custom_data': custom, 'topics_with_message_count': checked,
                'relative_file_paths': files})
    return out


def recording_account(custom: dict[str, str]) -> dict[str, Any] | None:
    """The recorder's loss account from a bag's ``custom_data`` (``None`` if it has none or it is not JSON)."""
    text = custom.get('rlt.recording')
    if not text:
        return None
    try:
        acc = json.loads(text)
    except ValueError:
        return None
    return acc if isinstance(acc, dict) else None


def _register_schema(typestore: Any, name: str, text: str) -> None:
    """Register a ``ros2msg`` schema (main definition plus ``MSG: pkg/Name`` sections) in ``typestore``."""
    from rosbags.typesys import get_types_from_msg
    types: dict[str, Any] = {}
    sections = text.split(_SEP + '\n')
    types.update(get_types_from_msg(sections[0], name))
    for sec in sections[1:]:
        head, _, body = sec.partition('\n')
        sub = head.removeprefix('MSG: ').strip()
        if '/msg/' not in sub:
            sub = sub.replace('/', '/msg/')
        types.update(get_types_from_msg(body, sub))
    typestore.register(types)


class BagSource:
    """One bag, opened for reading.

    An mcap bag is read chunk by chunk, each chunk verified against its CRC (:mod:`rlt_analysis.mcap_read`),
    with or without its ``metadata.yaml``: damaged chunks are skipped and reported, a cut file is read to its
    last intact chunk. A sqlite3 bag is read with ``rosbags`` (sqlite3 stores no checksum of its messages:
    only its database structure is checked).

    Args:
        path: Bag directory (or its ``.mcap`` file).

    Attributes:
        path: The bag directory.
        storage: ``mcap`` or ``sqlite3``.
        custom: The bag's ``custom_data`` (empty if the bag was not closed).
        topics: ``{topic: (type, message count or None)}`` (the counts the metadata announces).
        truncated: Empty, or why and where the bag ends early.
        damage: One line per damaged part of the file (empty: every chunk intact).
        integrity: What was verified and what was lost (see :meth:`integrity_report`).

    Raises:
        BagError: If the path is not a rosbag2 bag, or holds no ``/rlt/`` topics.
    """

    def __init__(self, path: Path) -> None:
        path = Path(path)
        if not path.exists():
            raise BagError(str(path), 'does not exist')
        if path.is_file():
            if path.suffix != '.mcap':
                raise BagError(str(path), 'not a rosbag2 bag (expected a bag directory with metadata.yaml)')
            path = path.parent
        self.path = path
        self.custom: dict[str, str] = {}
        self.truncated = ''
        self.damage: list[str] = []
        self._scan: Any = None
        info = read_metadata(path)
        meta_counts: dict[str, int] = {}
        if info is not None:
            self.storage = str(info.get('storage_identifier', ''))
            self.custom = dict(info.get('custom_data') or {})
            # {topic: (type, message count)}; the count is None for a bag without metadata (read from the file)
            self.topics: dict[str, tuple[str, int | None]] = {
                t['topic_metadata']['name']: (t['topic_metadata']['type'], int(t['message_count']))
                for t in info.get('topics_with_message_count', [])}
            meta_counts = {k: v[1] for k, v in self.topics.items() if v[1] is not None}
        else:
            self.storage = 'mcap' if sorted(path.glob('*.mcap')) else ''
            self.topics = {}
            if not self.storage:
                raise BagError(str(path), 'not a rosbag2 bag (no metadata.yaml and no .mcap file)')
        if self.storage == 'mcap':
            self._open_mcap(info, meta_counts)
        elif self.storage != 'sqlite3':
            raise BagError(str(path), f'unknown storage {self.storage!r} (known: mcap, sqlite3)')
        else:
            self.integrity: dict[str, Any] = {'storage': 'sqlite3', 'verified': False, 'damaged_chunks': [],
                                              'lost_messages': {}, 'truncated': ''}
        if not any(t.startswith('/rlt/') for t in self.topics):
            have = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(str(path), f'no /rlt/ topics: not a bag of the RTHT-RLT graph (topics: {have})')

    def _open_mcap(self, info: dict[str, Any] | None, meta_counts: dict[str, int]) -> None:
        from rlt_analysis.mcap_read import McapFormatError, McapScan
        files = [self.path / f for f in (info or {}).get('relative_file_paths', []) if f.endswith('.mcap')]
        files = [f for f in files if f.is_file()] or sorted(self.path.glob('*.mcap'))
        if not files:
            raise BagError(str(self.path), 'the metadata names an mcap storage, but there is no .mcap file')
        try:
            scan = self._scan = McapScan(files[0])
        except McapFormatError as exc:
            raise BagError(str(files[0]), str(exc)) from None
        except OSError as exc:
            raise BagError(str(files[0]), f'cannot read ({exc.strerror or exc})') from None
        if info is None:
            self.truncated = 'metadata.yaml missing: the recorder did not close the bag'
            for _cid, (topic, sid, _enc) in sorted(scan.channels.items()):
                self.topics.setdefault(topic, (scan.schemas.get(sid, ('',))[0], None))
        if scan.truncated:
            self.truncated = f'{self.truncated}; {scan.truncated}' if self.truncated else scan.truncated
        lost: dict[str, int | None] = dict(scan.lost())
        if meta_counts and (scan.damage or scan.truncated):
            # The metadata says what the bag held: what cannot be read of it is lost.
            read = scan.topic_counts()
            for topic, n in meta_counts.items():
                gone = n - read.get(topic, 0)
                if gone > 0:
                    lost[topic] = gone
            lost.pop('?', None)
        for d in scan.damage:
            when = '' if d.start_ns is None else f', messages logged {_clock(d.start_ns)}..{_clock(d.end_ns)}'
            held = '' if not d.lost else ', ' + ', '.join(
                f'{scan.channels.get(c, (f"channel {c}",))[0]} {n}' for c, n in sorted(d.lost.items()))
            self.damage.append(f'bytes {d.offset}..{d.offset + d.length}: {d.problem}{when}{held}')
        self.integrity = {
            'storage': 'mcap', 'file': str(files[0]), 'chunks': scan.chunks_total,
            'intact_chunks': scan.intact_chunks,
            'unverified_chunks': scan.unverified, 'summary_verified': scan.summary_ok,
            'verified': scan.unverified == 0 and scan.chunks_total > 0,
            'damaged_chunks': list(self.damage), 'truncated': scan.truncated,
            'lost_messages': {t: n for t, n in sorted(lost.items(), key=lambda kv: kv[0])},
        }

    def integrity_line(self) -> str:
        """One line: how much was verified, and what was damaged or lost."""
        i = self.integrity
        if i['storage'] != 'mcap':
            return 'sqlite3 storage: messages carry no checksum (not verified)'
        parts = [f'{i["intact_chunks"]} of {i["chunks"]} chunks intact']
        if i['unverified_chunks']:
            parts.append(f'{i["unverified_chunks"]} written without a CRC (not verified)')
        if i['damaged_chunks']:
            parts.append(f'{len(i["damaged_chunks"])} damaged parts')
        lost = i['lost_messages']
        if lost:
            known = {t: n for t, n in lost.items() if n is not None}
            text = ', '.join(f'{t} {n}' for t, n in known.items())
            parts.append(f'lost: {text or "an unknown number of messages"}'
                         + (' and an unknown number more' if len(known) < len(lost) and known else ''))
        if i['truncated']:
            parts.append(i['truncated'])
        return '; '.join(parts)

    # -- reading ---------------------------------------------------------------------------------------
    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        """Decoded messages of ``topics`` in the bag's order: ``(topic, receive time ns, message)``."""
        if not topics:
            return
        if self._scan is not None:
            typestore, registered = self._typestore()
            defs = {name: (enc, data) for name, enc, data in self._scan.schemas.values()}
            for topic, msgtype, ts, raw in self._scan.messages(topics):
                if msgtype not in registered:
                    enc, data = defs.get(msgtype, ('', b''))
                    if enc != 'ros2msg':
                        raise BagError(str(self.path), f'{topic}: no ros2msg definition of {msgtype!r} in the bag')
                    try:
                        _register_schema(typestore, msgtype, data.decode())
                    except Exception as exc:  # noqa: BLE001 - a definition rosbags cannot parse
                        raise BagError(str(self.path), f'{topic}: the definition of {msgtype} does not parse '
                                       f'({exc.__class__.__name__})') from None
                    registered.add(msgtype)
                try:
                    msg = typestore.deserialize_cdr(raw, msgtype)
                except Exception as exc:  # noqa: BLE001 - an intact chunk holding a message of another layout
                    raise BagError(str(self.path), f'{topic}: a message does not decode as {msgtype} '
                                   f'({exc.__class__.__name__})') from None
                yield topic, ts, msg
            return
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
        try:
            with AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
                conns = [c for c in reader.connections if c.topic in topics]
                if not conns:
                    return  # rosbags reads every message for an empty list
                for conn, ts, raw in reader.messages(connections=conns):
                    yield conn.topic, ts, reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # rosbags raises several types for damaged storage files
            if isinstance(exc, (KeyboardInterrupt, GeneratorExit)):
                raise
            raise BagError(str(self.path), f'cannot read the bag ({exc.__class__.__name__}: {exc})') from exc

    def _typestore(self) -> tuple[Any, set[str]]:
        """A typestore for this bag's definitions (Jazzy's standard types, and the bag's own as they are met),
        shared with every bag of the same definitions (building one costs about 5 ms; a report reads several
        bags, several times each)."""
        key = tuple(sorted((name, enc, data) for name, enc, data in self._scan.schemas.values()))
        types = _TYPESTORES.pop(key, None)
        if types is None:
            from rosbags.typesys import Stores, get_typestore
            types = (get_typestore(Stores.ROS2_JAZZY), set())
        _TYPESTORES[key] = types  # most recent last
        while len(_TYPESTORES) > 8:
            _TYPESTORES.pop(next(iter(_TYPESTORES)))
        return types

    # -- configuration -----------------------------------------------------------------------------------
    def run_config(self) -> dict[str, Any] | None:
        """The run's configuration document: from ``custom_data``, else from the latched topic."""
        text = self.custom.get('rlt.run_config')
        if not text and '/rlt/run_config' in self.topics:
            for _t, _ts, msg in self.messages({'/rlt/run_config'}):
                text = msg.data
                break
        if not text:
            return None
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise BagError(str(self.path), f'rlt.run_config is not JSON ({exc})') from exc
        _check_run_config(doc, str(self.path))
        return doc

    def recording_account(self) -> dict[str, Any] | None:
        """The recorder's loss account (``None`` if the bag was not closed by the recorder)."""
        return recording_account(self.custom)


def _clock(ns: int | None) -> str:
    """``12:00:01.234`` (local time) of a log time in ns since the epoch."""
    import time
    if ns is None:
        return '?'
    return time.strftime('%H:%M:%S', time.localtime(ns / 1e9)) + f'.{int(ns % 1_000_000_000) // 1_000_000:03d}'


#: What the report reads of a run configuration: ``(dotted key, type)``.
_RUN_CONFIG_KEYS = (('method', str), ('clock', str), ('ground_motion', dict), ('ground_motion.steps', int),
                    ('ground_motion.sha256', str), ('ground_motion.acceleration_m_s2', list),
                    ('parameters', dict), ('parameters.numerical_node', dict), ('parameters.numerical_node.dt', float),
                    ('parameters.restart_node', dict), ('parameters.restart_node.sample_period', float),
                    ('parameters.actuator_node', dict), ('parameters.actuator_node.damper_coefficient', float),
                    ('parameters.actuator_node.damper_exponent', float))


def _check_run_config(doc: Any, where: str) -> None:
    """Refuse a run configuration the report cannot use, naming the key (one line)."""
    if not isinstance(doc, dict):
        raise BagError(where, 'rlt.run_config is not a JSON object')
    for key, kind in _RUN_CONFIG_KEYS:
        node: Any = doc
        for part in key.split('.'):
            node = node.get(part) if isinstance(node, dict) else None
        ok = (isinstance(node, (int, float)) and not isinstance(node, bool)) if kind is float else \
            (isinstance(node, kind) and not isinstance(node, bool))
        if not ok:
            raise BagError(where, f'rlt.run_config: {key} is missing or not a {kind.__name__}')
