"""uwsim's MCAP writer (uwsim.app.mcap_writer) against the MCAP spec, read back by Foxglove's own
``mcap`` readers (the seeking one, which needs the summary, with CRC checks, and the streaming
one) and by hand where they do not look: the message indexes, the summary offsets and the
summary's CRC."""

from __future__ import annotations

import errno
import io
import os
import struct
import zlib

import lz4.frame
import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Footer, Message, MessageIndex, SummaryOffset
from mcap.stream_reader import StreamReader

from uwsim.app import mcap_writer
from uwsim.app.mcap_writer import McapFileWriter, message_head


def batch(rng, channel_ids, k: int, t0: int):
    """``k`` steps of Message records on ``channel_ids`` (random data of 0-90 bytes each, step i
    stamped t0 + i ms): (records, step lengths, offsets, log times, the messages)."""
    parts, lengths, offsets, times, messages = [], [], [], [], []
    for i in range(k):
        ns, at, step = t0 + i * 1_000_000, 0, []
        for channel in channel_ids:
            data = rng.bytes(int(rng.integers(0, 90)))
            step.append(at)
            parts += [message_head(channel, ns, len(data)), data]
            at += 31 + len(data)
            messages.append((channel, ns, data))
        lengths.append(at)
        offsets.append(step)
        times.append(ns)
    return b"".join(parts), np.array(lengths), np.array(offsets), np.array(times), messages


def write_sample(path, chunk_size=2000):
    """A file of single messages and batches on five channels, one of them added after the first
    chunks; returns the messages (channel id, log time, data) in the order written."""
    rng = np.random.default_rng(1)
    w = McapFileWriter(path, chunk_size=chunk_size, library="test")
    s1 = w.add_schema("a.A", "protobuf", b"\x01\x02")
    s2 = w.add_schema("b.B", "jsonschema", b'{"type": "object"}')
    channels = [w.add_channel(f"/t{i}", "protobuf" if i % 2 else "json", s1 if i % 2 else s2) for i in range(4)]
    written = []
    for b in range(6):
        records, lengths, offsets, times, messages = batch(rng, channels[:3], 40, 10**9 * b)
        w.add_records(memoryview(records), lengths, offsets, channels[:3], times)
        written += messages
        data = rng.bytes(300)
        w.add(channels[3], 10**9 * b + 40_000_005, data)
        written.append((channels[3], 10**9 * b + 40_000_005, data))
        if b == 2:
            channels.append(w.add_channel("/late", "json", s2))
        if b >= 2:
            w.add(channels[4], 10**9 * b + 40_000_007, b"{}")
            written.append((channels[4], 10**9 * b + 40_000_007, b"{}"))
    w.close()
    return written


def test_written_file_reads_back_whole_with_both_readers(tmp_path):
    """Every message, in the order written, on its channel, schema and log time, through the
    seeking reader (summary and chunk indexes, CRCs checked) and the streaming one; the
    statistics count them."""
    path = tmp_path / "a.mcap"
    written = write_sample(path)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        got = [(c.id, m.log_time, m.data, m.publish_time, s.name if s else None)
               for s, c, m in reader.iter_messages(log_time_order=False)]
    assert [(c, t, d) for c, t, d, _, _ in got] == written
    assert all(p == t for _, t, _, p, _ in got)
    assert {c.id: c.topic for c in summary.channels.values()} == {0: "/t0", 1: "/t1", 2: "/t2", 3: "/t3", 4: "/late"}
    assert {name for *_, name in got} == {"a.A", "b.B"}
    stats = summary.statistics
    assert stats.message_count == len(written) and stats.chunk_count == len(summary.chunk_indexes) > 10
    assert stats.channel_message_counts == {c: sum(1 for w in written if w[0] == c) for c in range(5)}
    assert (stats.message_start_time, stats.message_end_time) == (0, max(t for _, t, _ in written))
    with open(path, "rb") as f:
        streamed = [(c.id, m.log_time, m.data) for _, c, m in NonSeekingReader(f).iter_messages()]
    assert streamed == written


def test_chunks_message_indexes_and_summary_agree_with_the_records(tmp_path):
    """Each chunk: its CRC, time range and sizes as its records are; it is at most chunk_size
    plus one step long; one MessageIndex per channel it holds, listing every message of that
    channel in it at its offset; the chunk indexes point at the chunks and their message indexes;
    the summary offsets at their groups; the footer's CRC covers the summary."""
    path, chunk_size = tmp_path / "a.mcap", 2000
    write_sample(path, chunk_size)
    data = path.read_bytes()
    assert data[:8] == data[-8:] == mcap_writer.MAGIC
    chunks, indexes = [], {}  # file offset -> chunk; chunk offset -> {channel: (index offset, pairs)}
    at = None
    with open(path, "rb") as f:
        stream = StreamReader(f, emit_chunks=True)
        for record in stream.records:
            if isinstance(record, Chunk):
                chunks.append(record)
                at = len(chunks) - 1
                indexes[at] = {}
            elif isinstance(record, MessageIndex):
                indexes[at][record.channel_id] = record.records
    for i, chunk in enumerate(chunks):
        records = lz4.frame.decompress(chunk.data)
        assert chunk.compression == "lz4" and len(records) == chunk.uncompressed_size
        assert zlib.crc32(records) == chunk.uncompressed_crc
        messages, offset = {}, 0
        while offset < len(records):
            opcode, length = struct.unpack_from("<BQ", records, offset)
            assert opcode == 0x05  # only messages inside chunks
            channel, _, log_time = struct.unpack_from("<HIQ", records, offset + 9)
            messages.setdefault(channel, []).append((log_time, offset))
            offset += 9 + length
        assert offset == len(records) < chunk_size + 3 * (31 + 89)  # one step (or message) past full at most
        assert {c: sorted(p, key=lambda x: x[1]) for c, p in indexes[i].items()} == messages
        times = [t for pairs in messages.values() for t, _ in pairs]
        assert (chunk.message_start_time, chunk.message_end_time) == (min(times), max(times))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    for chunk, index in zip(chunks, summary.chunk_indexes):
        start = index.chunk_start_offset
        assert data[start] == 0x06 and struct.unpack_from("<Q", data, start + 1)[0] + 9 == index.chunk_length
        assert (index.message_start_time, index.message_end_time) == (chunk.message_start_time, chunk.message_end_time)
        assert index.compressed_size == len(chunk.data) and index.uncompressed_size == chunk.uncompressed_size
        end = start + index.chunk_length
        for channel, offset in index.message_index_offsets.items():
            assert data[offset] == 0x07 and struct.unpack_from("<H", data, offset + 9)[0] == channel
        lengths = sum(9 + struct.unpack_from("<Q", data, o + 1)[0] for o in index.message_index_offsets.values())
        assert min(index.message_index_offsets.values()) == end and lengths == index.message_index_length
    footer = Footer.read(_stream(data[-8 - 20:-8]))
    assert zlib.crc32(data[footer.summary_start:-8 - 4]) == footer.summary_crc
    offsets = []
    o = footer.summary_offset_start
    while data[o] == 0x0E:
        offsets.append(SummaryOffset.read(_stream(data[o + 9:o + 9 + 17])))
        o += 9 + 17
    assert [s.group_opcode for s in offsets] == [0x03, 0x04, 0x0B, 0x08]
    for group in offsets:
        o, end = group.group_start, group.group_start + group.group_length
        while o < end:
            assert data[o] == group.group_opcode
            o += 9 + struct.unpack_from("<Q", data, o + 1)[0]
        assert o == end


def _stream(b: bytes):
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(b))


def test_a_failed_write_keeps_the_chunks_before_and_refuses_more(tmp_path, monkeypatch):
    """The file system full after 5000 bytes: the write that meets it raises OSError (ENOSPC),
    every later call raises too and close only closes the file, which holds every chunk
    completely written before (the streaming reader's messages are the first ones written)."""
    class SmallDisk(io.FileIO):
        def write(self, data) -> int:
            if self.tell() + len(data) > 5000:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            return super().write(data)

    monkeypatch.setattr(mcap_writer, "open", lambda path, mode, buffering: SmallDisk(path, mode), raising=False)
    path = tmp_path / "a.mcap"
    w = McapFileWriter(path, chunk_size=1000, library="test")
    channel = w.add_channel("/a", "json", w.add_schema("s", "jsonschema", b"{}"))
    written = []
    with pytest.raises(OSError) as failed:
        for i in range(1000):
            data = bytes([i % 256]) * 100
            w.add(channel, i, data)
            written.append(data)
    assert failed.value.errno == errno.ENOSPC
    for call in (lambda: w.add(channel, 0, b"x"), lambda: w.add_channel("/b", "json", 1)):
        with pytest.raises(OSError, match="an earlier write failed"):
            call()
    w.close()
    got = []
    with open(path, "rb") as f:
        with pytest.raises(Exception):  # the cut end: no summary, no footer
            for record in StreamReader(f).records:
                if isinstance(record, Message):
                    got.append(record.data)
    assert 0 < len(got) < len(written) and got == written[:len(got)]
    assert path.stat().st_size <= 5000
