"""The mcap file format as the reader needs it: opcodes, record layouts, and the records that define
channels (pure Python, no rclpy).

Field readers that check every length against the record's end (:class:`McapFormatError` where one does
not fit), the parsing of schema and channel records, and the iteration over a chunk's records. What was
found damaged is reported as :class:`Damage`; an intact chunk is kept as :class:`Chunk`. The scan that uses
them is :mod:`rlt_analysis.mcap_read`; the summary section is read by :mod:`rlt_analysis.mcap_summary`.
"""

from __future__ import annotations

import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field

#: Buffers the readers take: a file map, a chunk's decompressed bytes, or a view of either.
Buffer = bytes | memoryview | mmap.mmap

MAGIC = b'\x89MCAP0\r\n'
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x08, 0x0B, 0x0F
REC = struct.Struct('<BQ')
U16, U32, U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
CHUNK_HEAD = struct.Struct('<QQQII')  # start, end, uncompressed size, crc, compression string length
MSG_HEAD = struct.Struct('<HIQQ')     # channel, sequence, log time, publish time
#: Largest record the reader believes in (a length beyond it is a damaged header).
MAX_RECORD = 1 << 34


class McapFormatError(Exception):
    """A record that does not parse (the caller turns it into a damage entry)."""


@dataclass
class Damage:
    """A part of the file that could not be read.

    Attributes:
        offset: Byte offset where it starts.
        length: Bytes skipped.
        problem: What is wrong, in a few words.
        start_ns, end_ns: Log-time range of the messages it held (from its header; ``None`` if unknown).
        lost: Messages it held per channel id (``None`` if unknown).
    """

    offset: int
    length: int
    problem: str
    start_ns: int | None = None
    end_ns: int | None = None
    lost: dict[int, int] | None = None


@dataclass
class Chunk:
    """A chunk read whole.

    Attributes:
        offset: Byte offset of the chunk record in the file.
        records: Its records, decompressed.
        channels: The channel ids of the messages it holds.
        verified: Its CRC was checked (false: it carries none).
    """

    offset: int
    records: bytes | memoryview
    channels: set[int] = field(default_factory=set)
    verified: bool = True


def read_string(buf: Buffer, pos: int, end: int) -> tuple[str, int]:
    """The length-prefixed UTF-8 string at ``pos`` and the position after it.

    Raises:
        McapFormatError: If it runs past ``end`` or is not UTF-8.
    """
    if pos + 4 > end:
        raise McapFormatError('string length past the record')
    n = U32.unpack_from(buf, pos)[0]
    pos += 4
    if pos + n > end:
        raise McapFormatError('string past the record')
    try:
        return bytes(buf[pos:pos + n]).decode(), pos + n
    except UnicodeDecodeError as exc:
        raise McapFormatError('string is not UTF-8') from exc


def read_bytes(buf: Buffer, pos: int, end: int, prefix: struct.Struct = U32) -> tuple[bytes, int]:
    """The length-prefixed bytes at ``pos`` (a ``prefix`` length) and the position after them.

    Raises:
        McapFormatError: If they run past ``end``.
    """
    if pos + prefix.size > end:
        raise McapFormatError('length past the record')
    n = prefix.unpack_from(buf, pos)[0]
    pos += prefix.size
    if pos + n > end:
        raise McapFormatError('data past the record')
    return bytes(buf[pos:pos + n]), pos + n

def parse_schema(buf: Buffer, pos: int, end: int, schemas: dict[int, tuple[str, str, bytes]]) -> None:
    """Enter the schema record whose body is ``buf[pos:end]`` in ``schemas`` (the first definition of an id
    stays).

    Raises:
        McapFormatError: If a field runs past the record.
    """
    sid = U16.unpack_from(buf, pos)[0]
    name, pos = read_string(buf, pos + 2, end)
    encoding, pos = read_string(buf, pos, end)
    data, _ = read_bytes(buf, pos, end)
    schemas.setdefault(sid, (name, encoding, data))


def parse_channel(buf: Buffer, pos: int, end: int, channels: dict[int, tuple[str, int, str]]) -> int:
    """Enter the channel record whose body is ``buf[pos:end]`` in ``channels`` (the first definition of an id
    stays); returns its id.

    Raises:
        McapFormatError: If a field runs past the record.
    """
    cid, sid = U16.unpack_from(buf, pos)[0], U16.unpack_from(buf, pos + 2)[0]
    topic, pos = read_string(buf, pos + 4, end)
    encoding, pos = read_string(buf, pos, end)
    channels.setdefault(cid, (topic, sid, encoding))
    return cid


def iter_records(buf: Buffer, schemas: dict[int, tuple[str, str, bytes]],
                 channels: dict[int, tuple[str, int, str]]) -> Iterator[tuple[int, int, int, int, int]]:
    """``(opcode, channel, log time, data start, data end)`` of the message records of a chunk's records
    ``buf``; schemas and channels are entered in ``schemas`` and ``channels`` on the way.

    Raises:
        McapFormatError: If a record is cut or does not parse.
    """
    pos, end = 0, len(buf)
    while pos < end:
        if pos + 9 > end:
            raise McapFormatError(f'a record header is cut at byte {pos} of the chunk')
        op, length = REC.unpack_from(buf, pos)
        body, stop = pos + 9, pos + 9 + length
        if stop > end:
            raise McapFormatError(f'a record runs past the chunk at byte {pos}')
        try:
            if op == OP_MESSAGE:
                if length < MSG_HEAD.size:
                    raise McapFormatError('short message record')
                cid, _seq, t, _pt = MSG_HEAD.unpack_from(buf, body)
                yield OP_MESSAGE, cid, t, body + MSG_HEAD.size, stop
            elif op == OP_SCHEMA:
                parse_schema(buf, body, stop, schemas)
            elif op == OP_CHANNEL:
                parse_channel(buf, body, stop, channels)
        except struct.error as exc:
            raise McapFormatError(f'a record does not parse at byte {pos} of the chunk') from exc
        pos = stop
