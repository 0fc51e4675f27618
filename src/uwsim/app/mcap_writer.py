"""A chunked, LZ4-compressed MCAP writer that takes many framed messages at once.

The MCAP format (https://mcap.dev/spec, version 0): magic, a Header, the data section (Schema and
Channel records, then Chunks, each followed by one MessageIndex per channel it holds), DataEnd, the
summary section (every Schema and Channel again, Statistics, a ChunkIndex per chunk), the
SummaryOffsets of its groups, the Footer and the magic again. Readers that seek use the summary;
a streaming reader (and ``uwsim repair``, for a file whose writer was killed) reads every complete
chunk without it.

Why not one call per message: a run writes about seven messages per control step, and a call per
message (Foxglove's SDK writer, 0.9 us each) was most of what writing run.mcap cost. Here a batch of
steps arrives as one byte string of ready Message records (:func:`message_head` is their layout;
``mcap_proto.StepEncoder.encode_records`` builds them) with their offsets, and indexing it is a few
numpy operations (:meth:`McapFileWriter.add_records`). Other messages come one at a time
(:meth:`McapFileWriter.add`).

Every chunk goes to the operating system as it fills (the file is unbuffered), so a run killed
outright keeps every complete chunk. A failed write raises OSError and the writer refuses any
further write (the file then ends after its last complete record).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import lz4.frame
import numpy as np

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08
STATISTICS, SUMMARY_OFFSET, DATA_END = 0x0B, 0x0E, 0x0F
COMPRESSION = "lz4"  # the LZ4 frame format, as the spec names it

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
MESSAGE_HEAD_BYTES = _MESSAGE_HEAD.size  # 31
MESSAGE_FIELDS = MESSAGE_HEAD_BYTES - 9  # the record's content before its data: channel .. publish time


def message_head(channel_id: int, log_time_ns: int, data_length: int) -> bytes:
    """A Message record up to its data: sequence 0 (none), publish time = log time."""
    return _MESSAGE_HEAD.pack(MESSAGE, MESSAGE_FIELDS + data_length, channel_id, 0, log_time_ns, log_time_ns)


def _string(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _record(opcode: int, content: bytes) -> bytes:
    return struct.pack("<BQ", opcode, len(content)) + content


def _map_u16_u64(pairs: dict) -> bytes:
    body = b"".join(struct.pack("<HQ", k, v) for k, v in sorted(pairs.items()))
    return struct.pack("<I", len(body)) + body


class McapFileWriter:
    """Writes one MCAP file at ``path`` (replacing it): chunks of about ``chunk_size`` bytes of
    records before compression, each compressed (LZ4) with its CRC-32, and the indexed summary
    at :meth:`close`."""

    def __init__(self, path: Path, *, chunk_size: int, library: str, profile: str = ""):
        self.chunk_size = chunk_size
        self._file = open(path, "wb", buffering=0)  # each chunk reaches the OS as it is written
        self._offset = 0  # of the next byte written
        self._head = bytearray(MAGIC + _record(HEADER, _string(profile) + _string(library)))  # not yet written
        self._failed: OSError | None = None
        self._schemas: list[bytes] = []  # their records, in id order (ids from 1)
        self._channels: list[bytes] = []  # their records, in id order (ids from 0)
        self._counts: list[int] = []  # messages per channel
        self._chunk_indexes: list[bytes] = []
        self._start, self._end = None, None  # the file's first and last log time
        self._new_chunk()

    # --- what the file holds
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema (written before the next chunk); its id (from 1)."""
        self._check()
        schema_id = len(self._schemas) + 1
        record = _record(SCHEMA, struct.pack("<H", schema_id) + _string(name) + _string(encoding)
                         + struct.pack("<I", len(data)) + data)
        self._head += record
        self._schemas.append(record)
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """A channel (written before the next chunk, the first that can hold its messages); its id
        (from 0)."""
        self._check()
        channel_id = len(self._channels)
        record = _record(CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                         + _string(message_encoding) + _map_u16_u64({}))
        self._head += record
        self._channels.append(record)
        self._counts.append(0)
        return channel_id

    # --- messages
    def add(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        """One message."""
        self._check()
        self._parts += (message_head(channel_id, log_time_ns, len(data)), data)
        times, offsets = self._singles.setdefault(channel_id, ([], []))
        times.append(log_time_ns)
        offsets.append(self._size)
        self._size += MESSAGE_HEAD_BYTES + len(data)
        self._counts[channel_id] += 1
        self._cover(log_time_ns, log_time_ns)
        if self._size >= self.chunk_size:
            self._write_chunk()

    def add_records(self, records: bytes, step_lengths: np.ndarray, offsets: np.ndarray, channel_ids,
                    log_times_ns: np.ndarray) -> None:
        """Many steps' Message records at once: ``records`` holds K steps one after the other, step
        k ``step_lengths[k]`` bytes with its records at ``offsets[k]`` (K, C) from its start, on the
        C ``channel_ids``, all stamped ``log_times_ns[k]``. A chunk may end between two steps."""
        self._check()
        step_lengths = np.asarray(step_lengths, dtype=np.int64)
        ends = np.cumsum(step_lengths)
        starts = ends - step_lengths
        times = np.asarray(log_times_ns, dtype=np.uint64)
        channel_ids = list(channel_ids)
        first = 0
        while first < len(step_lengths):
            base = int(starts[first])
            room = self.chunk_size - self._size  # the steps that start before the chunk is full go in it
            last = max(first + 1, int(np.searchsorted(starts, base + room, side="left")))
            at = offsets[first:last] + (starts[first:last] - base + self._size)[:, None]
            for c, channel_id in enumerate(channel_ids):
                self._batches.setdefault(channel_id, []).append((times[first:last], at[:, c]))
                self._counts[channel_id] += last - first
            self._parts.append(records[base:int(ends[last - 1])])
            self._size += int(ends[last - 1]) - base
            self._cover(int(times[first:last].min()), int(times[first:last].max()))
            first = last
            if self._size >= self.chunk_size:
                self._write_chunk()

    def _cover(self, lo: int, hi: int) -> None:
        self._chunk_start = lo if self._chunk_start is None else min(self._chunk_start, lo)
        self._chunk_end = hi if self._chunk_end is None else max(self._chunk_end, hi)

    # --- chunks
    def _new_chunk(self) -> None:
        self._parts: list = []
        self._size = 0
        self._singles: dict = {}  # channel id -> (log times, offsets) of messages added one at a time
        self._batches: dict = {}  # channel id -> [(log times, offsets) arrays] from add_records
        self._chunk_start = self._chunk_end = None

    def _message_indexes(self) -> list:
        """(channel id, its MessageIndex record) of the chunk's channels: (log time, offset) pairs
        in the order of the chunk."""
        out = []
        for channel_id in sorted(set(self._singles) | set(self._batches)):
            times = [t for t, _ in self._batches.get(channel_id, [])]
            offsets = [o for _, o in self._batches.get(channel_id, [])]
            if channel_id in self._singles:
                t, o = self._singles[channel_id]
                times.append(np.array(t, dtype=np.uint64))
                offsets.append(np.array(o, dtype=np.uint64))
            pairs = np.empty((sum(len(t) for t in times), 2), dtype="<u8")
            pairs[:, 0], pairs[:, 1] = np.concatenate(times), np.concatenate(offsets)
            pairs = pairs[np.argsort(pairs[:, 1], kind="stable")]
            body = pairs.tobytes()
            out.append((channel_id, _record(MESSAGE_INDEX, struct.pack("<HI", channel_id, len(body)) + body)))
        return out

    def _write_chunk(self) -> None:
        if not self._size:
            return
        records = b"".join(self._parts)
        compressed = lz4.frame.compress(records)
        start, end = self._chunk_start, self._chunk_end
        chunk = _record(CHUNK, struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                        + _string(COMPRESSION) + struct.pack("<Q", len(compressed)) + compressed)
        chunk_offset = self._offset + len(self._head)
        indexes, index_offsets, at = self._message_indexes(), {}, chunk_offset + len(chunk)
        for channel_id, record in indexes:
            index_offsets[channel_id] = at
            at += len(record)
        self._new_chunk()
        self._write(b"".join([chunk, *(record for _, record in indexes)]))
        self._chunk_indexes.append(_record(CHUNK_INDEX, struct.pack("<QQQQ", start, end, chunk_offset, len(chunk))
                                           + _map_u16_u64(index_offsets)
                                           + struct.pack("<Q", at - chunk_offset - len(chunk))
                                           + _string(COMPRESSION) + struct.pack("<QQ", len(compressed), len(records))))
        self._start = start if self._start is None else min(self._start, start)
        self._end = end if self._end is None else max(self._end, end)

    # --- the file
    def _check(self) -> None:
        if self._failed is not None:
            raise OSError(self._failed.errno, f"an earlier write failed: {self._failed.strerror or self._failed}")

    def _write(self, data: bytes) -> None:
        """Write the records not yet written (the header, schemas, channels), then ``data``."""
        self._check()
        if self._head:
            data, self._head = bytes(self._head) + data, bytearray()
        try:
            written = self._file.write(data)
            while written < len(data):  # an unbuffered file may take part of it
                written += self._file.write(memoryview(data)[written:])
        except OSError as exc:
            self._failed = exc
            raise
        self._offset += len(data)

    def close(self) -> None:
        """Write the last chunk, the summary and the footer, and close the file (only close it
        after a failed write)."""
        try:
            if self._failed is None:
                self._write_chunk()
                self._write_summary()
        finally:
            self._file.close()

    def _write_summary(self) -> None:
        self._write(_record(DATA_END, struct.pack("<I", 0)))  # no CRC of the data section
        summary_start = self._offset
        groups, parts, at = [], [], summary_start
        statistics = _record(STATISTICS, struct.pack(
            "<QHIIIIQQ", sum(self._counts), len(self._schemas), len(self._channels), 0, 0,
            len(self._chunk_indexes), self._start or 0, self._end or 0)
            + _map_u16_u64({i: n for i, n in enumerate(self._counts) if n}))
        for opcode, records in ((SCHEMA, self._schemas), (CHANNEL, self._channels), (STATISTICS, [statistics]),
                                (CHUNK_INDEX, self._chunk_indexes)):
            if records:
                length = sum(len(r) for r in records)
                groups.append((opcode, at, length))
                parts += records
                at += length
        offsets = [_record(SUMMARY_OFFSET, struct.pack("<BQQ", *g)) for g in groups]
        footer_head = struct.pack("<BQQQ", FOOTER, 20, summary_start, at)
        summary = b"".join(parts + offsets) + footer_head
        self._write(summary + struct.pack("<I", zlib.crc32(summary)) + MAGIC)
