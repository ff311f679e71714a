"""Reading rosbag2 bags of the graph (pure Python: ``rosbags``, and ``mcap`` for damaged files).

A bag closed by the recorder is read with ``rosbags``' ``AnyReader``. A bag whose recorder died (no
``metadata.yaml``, an mcap file without its summary, possibly cut mid-record) is read record by record
from the mcap stream up to the first damaged record, and :attr:`BagSource.truncated` says where it stopped.
Message types come from the definitions embedded in the bag, so no ROS installation is needed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

import yaml

from rlt_common.errors import BagError

_SEP = '=' * 80


def read_metadata(bag: Path) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of a bag's ``metadata.yaml``; ``None`` if the bag was not closed.

    Raises:
        BagError: If the file exists but is not rosbag2 metadata.
    """
    meta = Path(bag) / 'metadata.yaml'
    if not meta.is_file():
        return None
    try:
        return (yaml.safe_load(meta.read_text()) or {})['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(str(meta), f'not rosbag2 metadata ({exc.__class__.__name__})') from exc


def recording_account(custom: dict[str, str]) -> dict[str, Any] | None:
    """The recorder's loss account from a bag's ``custom_data`` (``None`` if it has none)."""
    text = custom.get('rlt.recording')
    return json.loads(text) if text else None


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

    Args:
        path: Bag directory (or its ``.mcap`` file).

    Attributes:
        path: The bag directory.
        storage: ``mcap`` or ``sqlite3``.
        custom: The bag's ``custom_data`` (empty if the bag was not closed).
        topics: ``{topic: (type, message count or None)}``.
        truncated: Empty, or why and where the bag ends early.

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
        self._mcap: Path | None = None
        info = read_metadata(path)
        if info is not None:
            self.storage = str(info.get('storage_identifier', ''))
            self.custom = dict(info.get('custom_data') or {})
            self.topics = {t['topic_metadata']['name']: (t['topic_metadata']['type'], int(t['message_count']))
                           for t in info.get('topics_with_message_count', [])}
        else:
            files = sorted(path.glob('*.mcap'))
            if not files:
                raise BagError(str(path), 'not a rosbag2 bag (no metadata.yaml and no .mcap file)')
            self.storage = 'mcap'
            self._mcap = files[0]
            self.truncated = 'metadata.yaml missing: the recorder did not close the bag'
            self.topics = {}
            for topic, msgtype, _ts, _raw in self._stream(None, decode=False, channels_only=True):
                self.topics[topic] = (msgtype, None)
        if not any(t.startswith('/rlt/') for t in self.topics):
            have = ', '.join(sorted(self.topics)) or 'none'
            raise BagError(str(path), f'no /rlt/ topics: not a bag of the RTHT-RLT graph (topics: {have})')

    # -- reading ---------------------------------------------------------------------------------------
    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, Any]]:
        """Decoded messages of ``topics`` in the bag's order: ``(topic, receive time ns, message)``."""
        if self._mcap is not None:
            for topic, _type, ts, msg in self._stream(topics, decode=True):
                yield topic, ts, msg
            return
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
        try:
            with AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
                conns = [c for c in reader.connections if c.topic in topics]
                for conn, ts, raw in reader.messages(connections=conns):
                    yield conn.topic, ts, reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # rosbags raises several types for damaged storage files
            if isinstance(exc, (KeyboardInterrupt, GeneratorExit)):
                raise
            raise BagError(str(self.path), f'cannot read the bag ({exc.__class__.__name__}: {exc})') from exc

    def _stream(self, topics: set[str] | None, *, decode: bool,
                channels_only: bool = False) -> Iterator[tuple[str, str, int, Any]]:
        """Records of a damaged mcap file, in file order, until the first one that cannot be read."""
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader
        from rosbags.typesys import Stores, get_typestore
        typestore = get_typestore(Stores.ROS2_JAZZY)
        schemas: dict[int, Schema] = {}
        channels: dict[int, tuple[str, str]] = {}
        registered: set[str] = set()
        assert self._mcap is not None
        with self._mcap.open('rb') as f:
            reader = StreamReader(f, skip_magic=False)
            it = reader.records
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    return
                except Exception as exc:  # end of a cut file: a short read or a bad record header
                    where = f'the mcap file ends in a damaged record near byte {f.tell()}'
                    self.truncated = f'{self.truncated}; {where}' if self.truncated else where
                    del exc
                    return
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    sch = schemas.get(rec.schema_id)
                    channels[rec.id] = (rec.topic, sch.name if sch else '')
                    if channels_only:
                        yield rec.topic, channels[rec.id][1], 0, None
                elif isinstance(rec, Message) and not channels_only:
                    topic, msgtype = channels.get(rec.channel_id, ('', ''))
                    if topics is not None and topic not in topics:
                        continue
                    if decode and msgtype not in registered:
                        sch = next(s for s in schemas.values() if s.name == msgtype)
                        _register_schema(typestore, msgtype, sch.data.decode())
                        registered.add(msgtype)
                    msg = typestore.deserialize_cdr(rec.data, msgtype) if decode else rec.data
                    yield topic, msgtype, rec.log_time, msg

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
            return json.loads(text)
        except ValueError as exc:
            raise BagError(str(self.path), f'rlt.run_config is not JSON ({exc})') from exc

    def recording_account(self) -> dict[str, Any] | None:
        """The recorder's loss account (``None`` if the bag was not closed by the recorder)."""
        return recording_account(self.custom)
