"""The mcap storage of the recorder's bags: chunks that verify themselves (pure Python, no rclpy).

``rosbags`` writes rosbag2's metadata and its mcap storage writes every chunk with a CRC of 0 ("not
computed"), so a flipped bit inside a bag went unnoticed. This storage writes the same rosbag2 mcap layout
(profile ``ros2``, a ``rosbag2`` metadata record holding the serialized metadata, schemas in ``ros2msg``,
channels with their offered QoS) from the MCAP specification (https://mcap.dev/spec), with:

* a CRC32 of every chunk's records (``uncompressed_crc``), of the data section (``DataEnd``) and of the
  summary (``Footer``), as rosbag2's own mcap plugin writes them;
* every chunk **self-contained**: the schema and channel records of the channels it holds come first in it,
  so any chunk that passes its CRC can be decoded alone, whatever else in the file is damaged;
* every chunk written to the operating system as soon as it is full (``chunk_size``, 1 MiB) or a second
  old (``chunk_age``; a real-time test records about 70 kB/s), so a recorder that is killed loses at most
  the chunk it was filling: a second of record.

:class:`CheckedWriter` is ``rosbags``' rosbag2 writer (metadata.yaml version 9) with this storage for mcap.
"""

from __future__ import annotations

import struct
import time
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag2 import StoragePlugin, Writer

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.rosbag2.enums import CompressionMode

MAGIC = b'\x89MCAP0\r\n'
#: Chunk payload size at which a chunk is closed and written (bytes).
CHUNK_SIZE = 1 << 20
#: Age at which a chunk is closed and written whatever its size (s of wall time).
CHUNK_AGE = 1.0
LIBRARY = 'rlt_recorder mcap storage 1'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x07, 0x08, 0x0B, 0x0C, 0x0D
OP_SUMMARY_OFFSET, OP_DATA_END = 0x0E, 0x0F

_REC = struct.Struct('<BQ')                 # opcode, content length
_MSG = struct.Struct('<BQHIQQ')             # record prefix + channel_id, sequence, log_time, publish_time
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


def _string(text: str | bytes) -> bytes:
    data = text.encode() if isinstance(text, str) else text
    return _U32.pack(len(data)) + data


def _map_str(entries: dict[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


def record(opcode: int, content: bytes) -> bytes:
    """One MCAP record: opcode, little-endian u64 length, content."""
    return _REC.pack(opcode, len(content)) + content


def schema_record(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(OP_SCHEMA, _U16.pack(schema_id) + _string(name) + _string(encoding) + _string(data))


def channel_record(channel_id: int, schema_id: int, topic: str, encoding: str, metadata: dict[str, str]) -> bytes:
    return record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id) + _string(topic) + _string(encoding)
                  + _map_str(metadata))


class McapStorage:
    """A ``rosbags`` storage writer (``add_msgtype``, ``add_connection``, ``write``, ``close``, ``abort``)
    producing a checked, chunked mcap file ``<bag>/<bag name>.mcap``.

    Args:
        path: The bag directory (created by the rosbags writer).
        compression: ``rosbags`` compression mode; chunks are stored uncompressed (zstd would cost the
            recorder CPU the test needs on a small host), whatever it says.
        chunk_size: Chunk payload size at which the chunk is written (bytes).
        chunk_age: Age at which the chunk is written whatever its size (s).

    Raises:
        OSError: If the file exists or cannot be created, or on any write error (ENOSPC, EIO): the caller
            stops writing; what was written before stays readable chunk by chunk.
    """

    # The open chunk: log times of its first and last message (ns), and when it was opened (monotonic s).
    _chunk_start: int
    _chunk_end: int
    _chunk_opened: float

    def __init__(self, path: Path, compression: CompressionMode | None = None, chunk_size: int = CHUNK_SIZE,
                 chunk_age: float = CHUNK_AGE) -> None:
        del compression
        self.path = Path(path) / f'{Path(path).name}.mcap'
        self._f: BinaryIO = self.path.open('xb')
        self._chunk_size = chunk_size
        self._chunk_age = chunk_age
        self._offset = 0
        self._data_crc = 0
        self._schemas: dict[str, tuple[int, bytes]] = {}      # msgtype -> (id, schema record)
        self._channels: dict[int, tuple[int, bytes]] = {}     # rosbags connection id -> (schema id, record)
        self._counts: dict[int, int] = {}
        self._chunk_indexes: list[bytes] = []
        self._start = 2**64 - 1
        self._end = 0
        self._new_chunk()
        self._emit(MAGIC + record(OP_HEADER, _string('ros2') + _string(LIBRARY)))

    # -- the StorageWriter protocol of rosbags -------------------------------------------------------------
    def add_msgtype(self, connection: Connection) -> None:
        fmt = 'ros2msg' if connection.msgdef.format == MessageDefinitionFormat.MSG else 'ros2idl'
        sid = len(self._schemas) + 1
        self._schemas[connection.msgtype] = (sid, schema_record(sid, connection.msgtype, fmt,
                                                                connection.msgdef.data.encode()))

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        sid = self._schemas[connection.msgtype][0]
        fmt = getattr(connection.ext, 'serialization_format', 'cdr')
        self._channels[connection.id] = (sid, channel_record(connection.id, sid, connection.topic, fmt,
                                                             {'offered_qos_profiles': offered_qos_profiles}))
        self._counts[connection.id] = 0

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        cid = connection.id
        if cid not in self._in_chunk:
            self._define(cid)
        index = self._index.get(cid)
        if index is None:
            index = self._index[cid] = []
        index.append((timestamp, self._size))
        # The chunk is kept as the list of its pieces (the message data is the subscriber's own bytes): no
        # copy until the kernel's, and the CRCs are taken piece by piece (joining them cost 5 times rosbags'
        # CPU per byte written).
        head = _MSG.pack(OP_MESSAGE, 22 + len(data), cid, 0, timestamp, timestamp)
        self._pieces += (head, data)
        self._size += len(head) + len(data)
        self._counts[cid] += 1
        if timestamp < self._chunk_start:
            self._chunk_start = timestamp
        if timestamp > self._chunk_end:
            self._chunk_end = timestamp
        if self._size >= self._chunk_size or time.monotonic() - self._chunk_opened > self._chunk_age:
            self._close_chunk()

    def close(self, version: int, metadata: str) -> None:
        """Write the last chunk, the rosbag2 metadata record, the summary and the footer."""
        del version
        self._close_chunk()
        meta = record(OP_METADATA, _string('rosbag2') + _map_str({'serialized_metadata': metadata}))
        meta_at = self._offset
        self._emit(meta)
        self._emit(record(OP_DATA_END, _U32.pack(self._data_crc)))
        summary_start = self._offset
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b''.join(rec for _sid, rec in self._schemas.values())),
            (OP_CHANNEL, b''.join(rec for _sid, rec in self._channels.values())),
            (OP_CHUNK_INDEX, b''.join(self._chunk_indexes)),
            (OP_METADATA_INDEX, record(OP_METADATA_INDEX, _U64.pack(meta_at) + _U64.pack(len(meta))
                                       + _string('rosbag2'))),
            (OP_STATISTICS, self._statistics()),
        ]
        summary = bytearray()
        offsets = bytearray()
        for op, body in groups:
            if body:
                offsets += record(OP_SUMMARY_OFFSET, bytes([op]) + _U64.pack(summary_start + len(summary))
                                  + _U64.pack(len(body)))
                summary += body
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer = _REC.pack(OP_FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(summary_offset_start)
        crc = zlib.crc32(footer, zlib.crc32(summary))
        self._f.write(summary + footer + _U32.pack(crc) + MAGIC)
        self._f.close()

    def abort(self) -> None:
        """Close the file as it is (no summary): readable up to the last chunk written."""
        if not self._f.closed:
            try:
                self._f.close()
            except OSError:
                pass

    # -- internals ------------------------------------------------------------------------------------------
    def _emit(self, data: bytes | memoryview) -> None:
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._f.write(data)
        self._offset += len(data)

    def _new_chunk(self) -> None:
        self._pieces: list[bytes | memoryview] = []
        self._size = 0
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._in_chunk: set[int] = set()
        self._schemas_in_chunk: set[int] = set()
        self._chunk_start = 2**64 - 1  # ns, log times of the open chunk's first and last message
        self._chunk_end = 0
        self._chunk_opened = time.monotonic()

    def _define(self, cid: int) -> None:
        """Put the schema and channel records of ``cid`` into the chunk, before its first message there."""
        sid, chan = self._channels[cid]
        if sid not in self._schemas_in_chunk:
            schema = next(rec for s, rec in self._schemas.values() if s == sid)
            self._pieces.append(schema)
            self._size += len(schema)
            self._schemas_in_chunk.add(sid)
        self._pieces.append(chan)
        self._size += len(chan)
        self._in_chunk.add(cid)

    def _close_chunk(self) -> None:
        if not self._index:
            return
        size, crc = self._size, 0
        for piece in self._pieces:
            crc = zlib.crc32(piece, crc)
        head = (_U64.pack(self._chunk_start) + _U64.pack(self._chunk_end) + _U64.pack(size) + _U32.pack(crc)
                + _string('') + _U64.pack(size))
        chunk_at = self._offset
        self._emit(_REC.pack(OP_CHUNK, len(head) + size) + head)
        for piece in self._pieces:
            self._emit(piece)
        chunk_len = self._offset - chunk_at
        index_at = self._offset
        index_offsets = bytearray()
        indexes = bytearray()
        for cid, entries in self._index.items():
            body = b''.join(_U64.pack(t) + _U64.pack(o) for t, o in entries)
            index_offsets += _U16.pack(cid) + _U64.pack(index_at + len(indexes))
            indexes += record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(body)) + body)
        self._emit(bytes(indexes))
        self._f.flush()  # the chunk is the unit of loss: hand it to the OS now
        self._chunk_indexes.append(record(
            OP_CHUNK_INDEX, _U64.pack(self._chunk_start) + _U64.pack(self._chunk_end) + _U64.pack(chunk_at)
            + _U64.pack(chunk_len) + _U32.pack(len(index_offsets)) + bytes(index_offsets)
            + _U64.pack(len(indexes)) + _string('') + _U64.pack(size) + _U64.pack(size)))
        self._start = min(self._start, self._chunk_start)
        self._end = max(self._end, self._chunk_end)
        self._new_chunk()

    def _statistics(self) -> bytes:
        counts = b''.join(_U16.pack(cid) + _U64.pack(n) for cid, n in sorted(self._counts.items()))
        start = 0 if self._start > self._end else self._start
        return record(OP_STATISTICS, _U64.pack(sum(self._counts.values())) + _U16.pack(len(self._schemas))
                      + _U32.pack(len(self._channels)) + _U32.pack(0) + _U32.pack(1)
                      + _U32.pack(len(self._chunk_indexes)) + _U64.pack(start) + _U64.pack(self._end)
                      + _U32.pack(len(counts)) + counts)


class CheckedWriter(Writer):
    """``rosbags``' rosbag2 writer whose mcap storage is :class:`McapStorage` (sqlite3 is rosbags' own)."""

    STORAGE_PLUGINS: Any = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: McapStorage}
