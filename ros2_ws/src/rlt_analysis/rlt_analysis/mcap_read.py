"""Reading an mcap file chunk by chunk, each chunk verified against its CRC (pure Python, no rclpy).

Whatever happened to the file, what is read from it is either intact or reported, never silently wrong:

* every chunk's records are checked against the chunk's CRC32 (``uncompressed_crc``); a chunk that fails
  is skipped and listed in :attr:`McapScan.damage` with its byte range, its time range and, from the
  message index records that follow it, how many messages of which topic it held;
* a damaged record header (the stream cannot be followed) is skipped to the next chunk the summary lists,
  or, without a usable summary, to the next position where a whole chunk parses and verifies;
* a file cut short (a recorder killed, a full disk) is read to its last intact chunk, whether or not the
  bag's ``metadata.yaml`` exists, and :attr:`McapScan.truncated` says where it ends;
* the summary is used only once its own CRC (in the footer) verifies; chunks written with a CRC of 0 (by
  ``rosbags``' writer, before the recorder wrote its own) are read but counted as unverified.

Every chunk the recorder writes (:mod:`rlt_recorder.mcap_storage`) starts with the schema and channel
records of the channels it holds, so an intact chunk decodes on its own; definitions found anywhere (other
chunks, the summary) serve chunks written otherwise.

This module is the scan (chunks verified, damage found and skipped) and the reading of what is intact; the
record layouts are :mod:`rlt_analysis.mcap_format`'s, the summary section :mod:`rlt_analysis.mcap_summary`'s.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path

from rlt_analysis.mcap_format import (
    CHUNK_HEAD,
    MAGIC,
    MAX_RECORD,
    MSG_HEAD,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_SCHEMA,
    REC,
    U16,
    U32,
    U64,
    Chunk,
    Damage,
    McapFormatError,
    iter_records,
    parse_channel,
    parse_schema,
    read_string,
)
from rlt_analysis.mcap_summary import read_summary

# The reader's errors and damage entries are imported from here (bag.py, the tests).
__all__ = ['MAGIC', 'MAX_RECORD', 'Damage', 'McapFormatError', 'McapScan']


class McapScan:
    """One mcap file, scanned and verified chunk by chunk.

    Args:
        path: The ``.mcap`` file.

    Attributes:
        schemas: ``{id: (name, encoding, data)}``.
        channels: ``{id: (topic, schema id, message encoding)}``.
        chunks_total: Chunks found (intact or not).
        unverified: Chunks that carry no CRC (read, not verified).
        damage: What could not be read, in file order.
        truncated: Empty, or where and how the file ends early.
        summary_ok: The summary section was found and its CRC verified.
        counts: Messages per channel id the statistics record announces (``None`` without a usable summary).

    Raises:
        McapFormatError: If the file is not an mcap file at all.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: dict[int, tuple[str, int, str]] = {}
        self.damage: list[Damage] = []
        self.truncated = ''
        self.unverified = 0
        self.chunks_total = 0
        self.summary_ok = False
        self.counts: dict[int, int] | None = None
        self._chunks: list[Chunk] = []
        self._summary_chunks: list[int] = []
        self._summary_index: dict[int, dict[int, int]] = {}  # chunk offset -> {channel: message index offset}
        with self.path.open('rb') as f:
            size = f.seek(0, 2)
            if size < len(MAGIC):
                raise McapFormatError(f'{size} bytes: not an mcap file')
            self._mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        if self._mm[:len(MAGIC)] != MAGIC:
            raise McapFormatError('no mcap magic at the start: not an mcap file')
        self.size = size
        self._read_summary()
        self._scan()

    @property
    def intact_chunks(self) -> int:
        """Chunks read whole (verified, or carrying no CRC)."""
        return len(self._chunks)

    def close(self) -> None:
        self._chunks.clear()
        try:
            self._mm.close()
        except BufferError:
            pass  # a message view is still held by the caller: the map goes with it

    def _read_summary(self) -> None:
        """Take in the summary section (:func:`~rlt_analysis.mcap_summary.read_summary`), damaged or not."""
        s = read_summary(self._mm, self.size, self.schemas, self.channels)
        if s.damage is not None:
            self.damage.append(s.damage)
        self.counts, self._summary_index, self._summary_chunks, self.summary_ok = s.counts, s.index, s.chunks, s.ok

    def _records(self, buf: bytes | memoryview | mmap.mmap) -> Iterator[tuple[int, int, int, int, int]]:
        """``(opcode, channel, log time, data start, data end)`` of the records of a chunk; schemas and
        channels are taken in on the way (:func:`~rlt_analysis.mcap_format.iter_records`)."""
        return iter_records(buf, self.schemas, self.channels)

    # -- chunks ---------------------------------------------------------------------------------------------
    def _chunk_at(self, pos: int) -> tuple[int, Chunk | Damage]:
        """The chunk record at ``pos``: its end, and the verified chunk or what is wrong with it."""
        mm = self._mm
        op, length = REC.unpack_from(mm, pos)
        end = pos + 9 + length
        if op != OP_CHUNK or length < CHUNK_HEAD.size + 8 or end > self.size:
            raise McapFormatError('not a whole chunk record')
        t0, t1, usize, crc, clen = CHUNK_HEAD.unpack_from(mm, pos + 9)
        q = pos + 9 + CHUNK_HEAD.size
        if clen > 16 or q + clen + 8 > end:
            raise McapFormatError('chunk header does not parse')
        compression = bytes(mm[q:q + clen]).decode(errors='replace')
        q += clen
        rlen = U64.unpack_from(mm, q)[0]
        q += 8
        if q + rlen != end:
            raise McapFormatError('chunk lengths disagree')
        self.chunks_total += 1
        lost = self._index_counts(pos, end)
        damaged = Damage(pos, end - pos, '', t0, t1, lost)
        if compression == '':
            records: bytes | memoryview = memoryview(mm)[q:end]
        elif compression == 'zstd':
            try:
                import zstandard
                records = zstandard.ZstdDecompressor().decompress(mm[q:end], max_output_size=usize)
            except Exception as exc:  # noqa: BLE001 - any decompression failure is damage of this chunk
                damaged.problem = f'does not decompress ({type(exc).__name__})'
                return end, damaged
        else:
            damaged.problem = f'unsupported compression {compression!r}'
            return end, damaged
        if len(records) != usize:
            damaged.problem = f'holds {len(records)} bytes, its header says {usize}'
            return end, damaged
        if crc and zlib.crc32(records) != crc:
            damaged.problem = 'fails its CRC'
            return end, damaged
        chunk = Chunk(pos, records, verified=bool(crc))
        try:
            for kind, cid, _t, _a, _b in self._records(records):
                if kind == OP_MESSAGE:
                    chunk.channels.add(cid)
        except McapFormatError as exc:
            damaged.problem = f'verifies but does not parse ({exc})' if crc else f'does not parse ({exc})'
            return end, damaged
        return end, chunk

    def _index_counts(self, chunk_at: int, chunk_end: int) -> dict[int, int] | None:
        """Messages per channel of a chunk, from the message index records written after it."""
        mm = self._mm
        offsets = self._summary_index.get(chunk_at)
        spots = sorted(offsets.values()) if offsets else None
        out: dict[int, int] = {}
        pos = chunk_end
        try:
            while True:
                if spots is not None:
                    if not spots:
                        break
                    pos = spots.pop(0)
                if pos + 15 > self.size or mm[pos] != OP_MESSAGE_INDEX:
                    break
                length = U64.unpack_from(mm, pos + 1)[0]
                cid, n = U16.unpack_from(mm, pos + 9)[0], U32.unpack_from(mm, pos + 11)[0]
                if n % 16 or n + 6 != length:
                    break
                out[cid] = n // 16
                pos += 9 + length
        except struct.error:
            pass
        return out or None

    # -- the scan -------------------------------------------------------------------------------------------
    def _scan(self) -> None:
        mm, size = self._mm, self.size
        pos = len(MAGIC)
        ended = False
        while pos < size:
            if pos + 9 > size:
                self.truncated = f'the mcap file ends inside a record header at byte {pos} of {size}'
                break
            op, length = REC.unpack_from(mm, pos)
            end = pos + 9 + length
            if op == OP_DATA_END and end <= size:
                ended = True
                break
            if op == OP_FOOTER or op == 0 or length > MAX_RECORD or end > size or (op > 0x0F and op < 0x80):
                nxt = self._resync(pos)
                if nxt is None and end > size and op in (OP_CHUNK, OP_MESSAGE_INDEX, OP_MESSAGE):
                    # nothing readable follows: the file was cut inside this record
                    self.truncated = (f'the mcap file ends in the middle of a record at byte {pos} '
                                      f'({size - pos} of its {9 + length} bytes are there)')
                    break
                skipped = self._skip(pos, 'record header', nxt)
                if skipped is None:
                    break
                pos = skipped
                continue
            if op == OP_CHUNK:
                try:
                    end, got = self._chunk_at(pos)
                except (McapFormatError, struct.error):
                    skipped = self._skip(pos, 'chunk header', self._resync(pos))
                    if skipped is None:
                        break
                    pos = skipped
                    continue
                if isinstance(got, Chunk):
                    self._chunks.append(got)
                    self.unverified += not got.verified
                else:
                    self.damage.append(got)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                try:
                    if op == OP_SCHEMA:
                        parse_schema(mm, pos + 9, end, self.schemas)
                    else:
                        parse_channel(mm, pos + 9, end, self.channels)
                except (McapFormatError, struct.error):
                    self.damage.append(Damage(pos, end - pos, 'a schema or channel record does not parse'))
            elif not self._plausible(op, pos, length):
                # a flipped opcode or length would otherwise swallow a chunk silently: resynchronise
                skipped = self._skip(pos, 'record', self._resync(pos))
                if skipped is None:
                    break
                pos = skipped
                continue
            elif op == OP_MESSAGE:
                self.damage.append(Damage(pos, end - pos, 'a message outside any chunk (not verifiable; skipped)',
                                          lost={U16.unpack_from(mm, pos + 9)[0]: 1} if length >= 2 else None))
            pos = end
        if not ended and not self.truncated:
            self.truncated = f'the mcap file ends at byte {size} without its data-end record and summary'
        seen = {c.offset for c in self._chunks} | {d.offset for d in self.damage}
        covered = [(d.offset, d.offset + d.length) for d in self.damage]
        for at in self._summary_chunks:
            if at not in seen and not any(a <= at < b for a, b in covered):
                self.damage.append(Damage(at, 0, 'a chunk the summary lists was not found where it says',
                                          lost=self._index_counts(at, at)))
        self.damage.sort(key=lambda d: d.offset)

    def _skip(self, pos: int, what: str, nxt: int | None) -> int | None:
        """Record a damaged ``what`` at ``pos`` and return where reading goes on (``nxt``, the next readable
        chunk), or ``None`` (the file cannot be followed past it: the rest is recorded as lost)."""
        if nxt is None:
            self.truncated = f'the mcap file cannot be followed past byte {pos} (damaged {what})'
            self.damage.append(Damage(pos, self.size - pos, f'a damaged {what}; nothing after it could be read',
                                      lost=self._lost_between(pos, self.size)))
            return None
        self.damage.append(Damage(pos, nxt - pos, f'a damaged {what} (skipped to the next chunk)',
                                  lost=self._lost_between(pos, nxt)))
        return nxt

    def _plausible(self, op: int, pos: int, length: int) -> bool:
        """Whether a record other than a chunk, schema or channel is what its opcode says (light checks)."""
        mm = self._mm
        try:
            if op == OP_MESSAGE_INDEX:
                return length >= 6 and U32.unpack_from(mm, pos + 11)[0] + 6 == length
            if op == OP_MESSAGE:
                return length >= MSG_HEAD.size
            if op == OP_DATA_END:
                return length == 4
            if op == 0x01:  # header: two strings
                _name, q = read_string(mm, pos + 9, pos + 9 + length)
                _lib, q = read_string(mm, q, pos + 9 + length)
                return q == pos + 9 + length
            if op == 0x0C:  # metadata: a string and a map
                _name, q = read_string(mm, pos + 9, pos + 9 + length)
                return q + 4 + U32.unpack_from(mm, q)[0] == pos + 9 + length
        except (struct.error, McapFormatError):
            return False
        return True  # attachments, indexes, private records: skipped

    def _lost_between(self, start: int, stop: int) -> dict[int, int] | None:
        """Messages of the chunks the summary lists in ``[start, stop)`` (``None`` without a summary)."""
        if not self.summary_ok:
            return None
        out: dict[int, int] = {}
        for at in self._summary_chunks:
            if start <= at < stop:
                for cid, n in (self._index_counts(at, at) or {}).items():
                    out[cid] = out.get(cid, 0) + n
        return out

    def _resync(self, pos: int) -> int | None:
        """The offset of the next readable chunk after a damaged header at ``pos``, or ``None``."""
        later = [c for c in self._summary_chunks if c > pos]
        if later:
            return later[0]
        mm = self._mm
        q = pos + 1
        while True:
            q = mm.find(bytes([OP_CHUNK]), q)
            if q < 0 or q + 9 + CHUNK_HEAD.size > self.size:
                return None
            try:
                total = self.chunks_total
                _end, got = self._chunk_at(q)
                self.chunks_total = total  # counted again when the scan reaches it
                if isinstance(got, Chunk) and got.verified:
                    return q
            except (McapFormatError, struct.error):
                pass
            q += 1

    # -- reading --------------------------------------------------------------------------------------------
    def topic_counts(self) -> dict[str, int]:
        """Messages readable per topic."""
        out: dict[str, int] = {}
        for ch in self._chunks:
            for kind, cid, _t, _a, _b in self._records(ch.records):
                if kind == OP_MESSAGE and cid in self.channels:
                    topic = self.channels[cid][0]
                    out[topic] = out.get(topic, 0) + 1
        return out

    def lost(self) -> dict[str, int | None]:
        """Messages lost per topic in damaged chunks (``None``: a damaged part whose content is unknown)."""
        out: dict[str, int | None] = {}
        for d in self.damage:
            if d.lost is None:
                out['?'] = None
                continue
            for cid, n in d.lost.items():
                topic = self.channels.get(cid, (f'channel {cid}',))[0]
                prev = out.get(topic, 0)
                out[topic] = None if prev is None else prev + n
        return out

    def messages(self, topics: set[str] | None) -> Iterator[tuple[str, str, int, memoryview | bytes]]:
        """``(topic, schema name, log time ns, CDR bytes)`` of the intact chunks, in file order."""
        wanted = None if topics is None else {cid for cid, ch in self.channels.items() if ch[0] in topics}
        for ch in self._chunks:
            if wanted is not None and not (ch.channels & wanted):
                continue
            buf = ch.records
            for kind, cid, t, a, b in self._records(buf):
                if kind != OP_MESSAGE or (wanted is not None and cid not in wanted) or cid not in self.channels:
                    continue
                topic, sid, _enc = self.channels[cid]
                yield topic, self.schemas.get(sid, ('', '', b''))[0], t, buf[a:b]
