"""The summary section of an mcap file: its footer, its CRC, and what it lists (pure Python, no rclpy).

Used only once the summary's own CRC (in the footer) verifies: the chunks it lists (where the scan can
resynchronise past a damaged record), the message index offsets of each (how many messages of which channel
a damaged chunk held), and the message counts of the statistics record.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field

from rlt_analysis.mcap_format import (
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK_INDEX,
    OP_FOOTER,
    OP_SCHEMA,
    OP_STATISTICS,
    REC,
    U16,
    U32,
    U64,
    Damage,
    McapFormatError,
    parse_channel,
    parse_schema,
)


@dataclass
class Summary:
    """What the summary section says.

    Attributes:
    ok: It was found and its CRC verified, and it parsed.
    chunks: Offsets of the chunks it lists, in file order (empty unless ``ok``).
    index: ``{chunk offset: {channel: message index offset}}`` (what parsed, even if the rest did not).
    counts: Messages per channel id the statistics record announces (``None`` without a usable summary).
    damage: What was wrong with it, if anything.
    """

    ok: bool = False
    chunks: list[int] = field(default_factory=list)
    index: dict[int, dict[int, int]] = field(default_factory=dict)
    counts: dict[int, int] | None = None
    damage: Damage | None = None


def read_summary(mm: mmap.mmap, size: int, schemas: dict[int, tuple[str, str, bytes]],
                 channels: dict[int, tuple[str, int, str]]) -> Summary:
    """The summary section of the mapped file ``mm`` of ``size`` bytes; its schema and channel records are
    entered in ``schemas`` and ``channels``.

    Args:
        mm: The file, mapped.
        size: Its size (bytes).
        schemas: ``{id: (name, encoding, data)}``, filled.
        channels: ``{id: (topic, schema id, message encoding)}``, filled.

    Returns:
        The summary; ``Summary()`` when the file has no footer (cut short, or written without one).
    """
    s = Summary()
    foot = size - len(MAGIC) - 29  # footer record: opcode, length, 8 + 8 + 4
    if foot < len(MAGIC) or mm[size - len(MAGIC):] != MAGIC or mm[foot] != OP_FOOTER:
        return s
    if U64.unpack_from(mm, foot + 1)[0] != 20:
        return s
    start, offsets_start = U64.unpack_from(mm, foot + 9)[0], U64.unpack_from(mm, foot + 17)[0]
    crc = U32.unpack_from(mm, foot + 25)[0]
    if not len(MAGIC) < start <= foot:
        return s
    if crc and zlib.crc32(mm[start:foot + 25]) != crc:
        s.damage = Damage(start, size - start, 'the summary fails its CRC (not used)')
        return s
    try:
        pos = start
        chunk_offsets: list[int] = []
        while pos < min(offsets_start or foot, foot):
            op, length = REC.unpack_from(mm, pos)
            body, end = pos + 9, pos + 9 + length
            if end > foot:
                raise McapFormatError('summary record past the footer')
            if op == OP_SCHEMA:
                parse_schema(mm, body, end, schemas)
            elif op == OP_CHANNEL:
                parse_channel(mm, body, end, channels)
            elif op == OP_CHUNK_INDEX:
                at = U64.unpack_from(mm, body + 16)[0]
                chunk_offsets.append(at)
                n = U32.unpack_from(mm, body + 32)[0]
                idx = {}
                for k in range(n // 10):
                    q = body + 36 + 10 * k
                    idx[U16.unpack_from(mm, q)[0]] = U64.unpack_from(mm, q + 2)[0]
                s.index[at] = idx
            elif op == OP_STATISTICS:
                n = U32.unpack_from(mm, body + 42)[0]
                s.counts = {U16.unpack_from(mm, body + 46 + 10 * k)[0]:
                            U64.unpack_from(mm, body + 48 + 10 * k)[0] for k in range(n // 10)}
            pos = end
    except (struct.error, McapFormatError):
        s.counts = None
        s.damage = Damage(start, size - start, 'the summary does not parse (not used)')
        return s
    s.chunks = sorted(chunk_offsets)
    s.ok = True
    return s
