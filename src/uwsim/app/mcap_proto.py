"""Protobuf schemas and a batch encoder for run.mcap's per-step topics.

``foxglove.FrameTransforms`` and ``foxglove.PoseInFrame`` use Foxglove's official protobuf
schemas (as the installed foxglove SDK embeds them); the ``uwsim.*`` messages are described here
(file ``uwsim/messages.proto``, proto2 so that every field has presence). Each schema's data is a
``FileDescriptorSet`` holding its file and the files it imports, the form Foxglove and
``mcap-protobuf-support`` read.

Messages are encoded by hand, many steps at once (:class:`StepEncoder`): every byte but the
timestamps' and a few per-step strings is fixed for the run, so a batch of steps is one gather of
bytes from the steps' numbers (little-endian doubles, bitwise) and constant tag and length bytes.
The standard protobuf decoder reads them (tests/test_foxglove.py checks every field).
"""

from __future__ import annotations

import struct

import numpy as np

TIMESTAMP_FILE = "google/protobuf/timestamp.proto"
UWSIM_FILE = "uwsim/messages.proto"

# field name, number, type ("double", "string", "uint32", "timestamp"), repeated
_UWSIM_MESSAGES = {
    "State": ("t: sim time (s); eta = [x, y, z (m, NED), phi, theta, psi (rad)]; nu, nu_r = [u, v, w (m/s), "
              "p, q, r (rad/s)], body FRD; nu_r relative to the water",
              [("timestamp", 1, "timestamp", False), ("t", 2, "double", False), ("eta", 3, "double", True),
               ("nu", 4, "double", True), ("nu_r", 5, "double", True)]),
    "Actuators": ("t: sim time (s); actuator commands and actual values, in the order of names (N or rad)",
                  [("timestamp", 1, "timestamp", False), ("t", 2, "double", False), ("names", 3, "string", True),
                   ("command", 4, "double", True), ("actual", 5, "double", True)]),
    "Wrench": ("applied body wrench [X, Y, Z (N), K, M, N (N m)], FRD, about the body origin",
               [("timestamp", 1, "timestamp", False), ("wrench", 2, "double", True)]),
    "Current": ("water velocity at the vehicle (m/s, NED)",
                [("timestamp", 1, "timestamp", False), ("velocity_ned", 2, "double", True)]),
    "ControllerInfo": ("t: sim time (s); status, solve time (s), cost (NaN when none), predicted poses (rows of "
                       "eta, predicted_eta_width numbers each, flat; empty when none), and extra details as a "
                       "JSON object (e.g. allocation_unmet: wrench components the allocator could not meet)",
                       [("timestamp", 1, "timestamp", False), ("t", 2, "double", False),
                        ("status", 3, "string", False), ("solve_time", 4, "double", False),
                        ("cost", 5, "double", False), ("predicted_eta", 6, "double", True),
                        ("predicted_eta_width", 7, "uint32", False), ("extra", 8, "string", False)]),
}
"""The uwsim.* messages: description and fields."""

PREDICTED_ETA_WIDTH = 6  # numbers per predicted row (eta)


def _file_set(*files) -> bytes:
    """A serialised FileDescriptorSet of FileDescriptorProtos, dependencies first."""
    from google.protobuf import descriptor_pb2

    return descriptor_pb2.FileDescriptorSet(file=list(files)).SerializeToString()


def _timestamp_file():
    from google.protobuf import descriptor_pb2, timestamp_pb2

    proto = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(proto)
    return proto


def _uwsim_file():
    """uwsim/messages.proto as a FileDescriptorProto (proto2, packed repeated doubles)."""
    from google.protobuf import descriptor_pb2 as d

    F = d.FieldDescriptorProto
    types = {"double": F.TYPE_DOUBLE, "string": F.TYPE_STRING, "uint32": F.TYPE_UINT32, "timestamp": F.TYPE_MESSAGE}
    proto = d.FileDescriptorProto(name=UWSIM_FILE, package="uwsim", syntax="proto2", dependency=[TIMESTAMP_FILE])
    for name, (_, fields) in _UWSIM_MESSAGES.items():
        message = proto.message_type.add(name=name)
        for field_name, number, kind, repeated in fields:
            field = message.field.add(name=field_name, number=number, type=types[kind],
                                      label=F.LABEL_REPEATED if repeated else F.LABEL_OPTIONAL)
            if kind == "timestamp":
                field.type_name = ".google.protobuf.Timestamp"
            if repeated and kind == "double":
                field.options.packed = True
    return proto


def protobuf_schemas() -> dict:
    """Schema name -> serialised FileDescriptorSet, for the protobuf topics of run.mcap."""
    from foxglove import messages

    out = {f"foxglove.{name}": getattr(messages, name).get_schema().data for name in ("FrameTransforms", "PoseInFrame")}
    files = (_timestamp_file(), _uwsim_file())
    out |= {f"uwsim.{name}": _file_set(*files) for name in _UWSIM_MESSAGES}
    return out


def uwsim_descriptions() -> dict:
    """Schema name -> what a uwsim.* message holds (units and frames)."""
    return {f"uwsim.{name}": text for name, (text, _) in _UWSIM_MESSAGES.items()}


# ------------------------------------------------------------------ encoding
def varint(n: int) -> bytes:
    """Protobuf's base-128 varint of ``n`` (a negative int64 as its 64-bit two's complement)."""
    n &= (1 << 64) - 1
    out = bytearray()
    while n >= 0x80:
        out.append(n & 0x7F | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def key(field: int, wire: int) -> bytes:
    """A field's tag (wire type 0 varint, 1 fixed 64-bit, 2 length-delimited)."""
    return varint(field << 3 | wire)


def length_delimited(field: int, payload: bytes) -> bytes:
    return key(field, 2) + varint(len(payload)) + payload


def double(field: int, value: float) -> bytes:
    return key(field, 1) + struct.pack("<d", value)


class _Stamp:
    """Where a message's ``timestamp`` field (1, a google.protobuf.Timestamp) goes: :data:`TS`."""


TS = _Stamp()


class Var:
    """Where a per-step byte string goes (a whole encoded field), by its index in the step's strings."""

    def __init__(self, index: int):
        self.index = index


class Sub:
    """A length-delimited field holding a nested message (a list of items)."""

    def __init__(self, field: int, items: list):
        self.field, self.items = field, items


def vector(field: int, cols) -> Sub:
    """A nested message of doubles (fields 1, 2, ...) from the step numbers' columns ``cols``
    (an int) or constants (a float)."""
    items = []
    for i, c in enumerate(cols, start=1):
        items += [double(i, c)] if isinstance(c, float) else [key(i, 1), c]
    return Sub(field, items)


def packed(field: int, cols) -> list:
    """A packed repeated double field of the step numbers' columns ``cols``."""
    cols = list(cols)
    return [key(field, 2) + varint(8 * len(cols)), *cols] if cols else []


def _has_ts(items) -> bool:
    return any(i is TS for i in items)


def _size(items) -> int:
    """Bytes of ``items`` (bytes, columns and fixed nested messages)."""
    n = 0
    for i in items:
        if isinstance(i, Sub):
            inner = _size(i.items)
            n += len(key(i.field, 2) + varint(inner)) + inner
        else:
            n += len(i) if isinstance(i, bytes) else 8
    return n


class _Topic:
    """One message's items compiled: the bytes fixed for the run go to the batch's gather (as
    segments), the rest (timestamps, the length headers of the nested messages holding one, per-step
    strings) to a bytes format per timestamp length."""

    def __init__(self, items: list, segments: list):
        self.parts = []  # ("hdr", field, size without its timestamp) | TS | Var | ("seg", start, stop)
        run = []
        for item in self._expand(items):
            if isinstance(item, (bytes, int)):
                run.append(item)
                continue
            if run:
                self.parts.append(self._segment(run, segments))
                run = []
            self.parts.append(item)
        if run:
            self.parts.append(self._segment(run, segments))
        self._formats: dict = {}

    def _expand(self, items):
        """The items with nested messages opened: a fixed one into its bytes and columns, one holding
        the timestamp (directly) into a length header that the timestamp's length completes."""
        for i in items:
            if isinstance(i, Sub) and _has_ts(i.items):
                rest = [j for j in i.items if j is not TS]
                if any(isinstance(j, Var) or isinstance(j, Sub) and _has_ts(j.items) for j in rest):
                    raise ValueError("a nested message with a timestamp holds bytes, columns and fixed messages only")
                yield ("hdr", i.field, _size(rest))
                yield from self._expand(i.items)
            elif isinstance(i, Sub):
                yield key(i.field, 2) + varint(_size(i.items))
                yield from self._expand(i.items)
            else:
                yield i

    @staticmethod
    def _segment(run: list, segments: list) -> tuple:
        start = sum(_size(s) for s in segments)
        segments.append(run)
        return ("seg", start, start + _size(run))

    def format(self, ts_length: int) -> tuple:
        """The bytes format of this message for a timestamp field of ``ts_length`` bytes, and what
        fills each ``%b``: TS, a Var, or a (start, stop) slice of the step's segment bytes."""
        cached = self._formats.get(ts_length)
        if cached is None:
            fmt, fill = [], []
            for part in self.parts:
                if isinstance(part, tuple) and part[0] == "hdr":
                    fmt.append((key(part[1], 2) + varint(part[2] + ts_length)).replace(b"%", b"%%"))
                else:
                    fmt.append(b"%b")
                    fill.append(part[1:] if isinstance(part, tuple) else part)
            cached = self._formats[ts_length] = (b"".join(fmt), tuple(fill))
        return cached


class StepEncoder:
    """Encodes the messages of ``topics`` (name -> items: bytes, column ints, TS, Var, Sub) for
    many steps at once from their numbers (K, C) and timestamps."""

    def __init__(self, topics: dict):
        self._segments: list = []
        self.topics = {name: _Topic(items, self._segments) for name, items in topics.items()}
        self._gather = self._gather_index()
        self._seconds, self._nanos = {}, {}

    def _gather_index(self) -> tuple:
        """Constants pool and, per byte of a step's segments, where it comes from: byte 8 c + j of
        the step's numbers (column c), or ``8 C + i`` of the constants pool (C = column count,
        known at each batch: stored as -1 - i and shifted then)."""
        consts, index = bytearray(), []
        for run in self._segments:
            for item in run:
                if isinstance(item, bytes):
                    index += [-1 - (len(consts) + i) for i in range(len(item))]
                    consts += item
                else:
                    index += range(8 * item, 8 * item + 8)
        return np.frombuffer(bytes(consts), dtype=np.uint8), np.array(index, dtype=np.int64)

    def timestamp(self, ns: int) -> bytes:
        """The encoded ``timestamp`` field (1) of a stamp in nanoseconds (zero parts left out)."""
        sec, nsec = divmod(ns, 1_000_000_000)
        s = self._seconds.get(sec)
        if s is None:
            s = self._seconds[sec] = key(1, 0) + varint(sec) if sec else b""
        n = self._nanos.get(nsec)
        if n is None:
            n = self._nanos[nsec] = key(2, 0) + varint(nsec) if nsec else b""
        return length_delimited(1, s + n)

    def encode(self, numbers: np.ndarray, ns: list, strings: list) -> list:
        """Per step, the encoded messages in the order of ``topics``. ``numbers``: (K, C) floats;
        ``ns``: K stamps; ``strings``: K tuples of encoded fields for the Var items."""
        consts, index = self._gather
        k, c = numbers.shape
        source = np.empty((k, 8 * c + len(consts)), dtype=np.uint8)
        source[:, :8 * c] = np.ascontiguousarray(numbers, dtype="<f8").view(np.uint8)
        source[:, 8 * c:] = consts
        index = np.where(index < 0, 8 * c - 1 - index, index)
        blob = memoryview(source[:, index].tobytes())
        width = len(index)
        out = []
        topics = list(self.topics.values())
        for step, (stamp, texts) in enumerate(zip(ns, strings)):
            ts, base = self.timestamp(stamp), step * width
            messages = []
            for topic in topics:
                fmt, fill = topic.format(len(ts))
                messages.append(fmt % tuple(ts if f is TS else texts[f.index] if isinstance(f, Var)
                                            else blob[base + f[0]:base + f[1]] for f in fill))
            out.append(messages)
        return out
