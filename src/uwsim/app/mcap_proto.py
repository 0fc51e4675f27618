"""Protobuf schemas and a batch encoder for run.mcap's per-step topics.

``foxglove.FrameTransforms``, ``foxglove.PoseInFrame`` and ``foxglove.SceneUpdate`` (the predicted
path and the trail, :class:`LineStripUpdate`) use Foxglove's official protobuf schemas (as the installed foxglove SDK embeds them); the ``uwsim.*`` messages are described here
(file ``uwsim/messages.proto``, proto2 so that every field has presence; each message's units and
frames are its leading comment in the schema). Each schema's data is a
``FileDescriptorSet`` holding its file and the files it imports, the form Foxglove and
``mcap-protobuf-support`` read.

Messages are encoded by hand, many steps at once (:class:`StepEncoder`): a message's layout is
fixed for the run but for the length of its timestamp and a few per-step strings (last in their
message), so the steps of a batch whose timestamps have the same length are one gather of bytes from
their numbers (little-endian doubles, bitwise), timestamps and constant tag and length bytes.
The standard protobuf decoder reads them (tests/test_foxglove.py checks every field).
"""

from __future__ import annotations

import functools
import operator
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
    """uwsim/messages.proto as a FileDescriptorProto (proto2, packed repeated doubles; each
    message's description as its leading comment)."""
    from google.protobuf import descriptor_pb2 as d

    F = d.FieldDescriptorProto
    types = {"double": F.TYPE_DOUBLE, "string": F.TYPE_STRING, "uint32": F.TYPE_UINT32, "timestamp": F.TYPE_MESSAGE}
    proto = d.FileDescriptorProto(name=UWSIM_FILE, package="uwsim", syntax="proto2", dependency=[TIMESTAMP_FILE])
    for index, (name, (description, fields)) in enumerate(_UWSIM_MESSAGES.items()):
        message = proto.message_type.add(name=name)
        proto.source_code_info.location.add(path=[4, index], span=[0, 0, 0], leading_comments=f" {description}\n")
        for field_name, number, kind, repeated in fields:
            field = message.field.add(name=field_name, number=number, type=types[kind],
                                      label=F.LABEL_REPEATED if repeated else F.LABEL_OPTIONAL)
            if kind == "timestamp":
                field.type_name = ".google.protobuf.Timestamp"
            if repeated and kind == "double":
                field.options.packed = True
    return proto


@functools.cache
def protobuf_schemas() -> dict:
    """Schema name -> serialised FileDescriptorSet, for the protobuf topics of run.mcap."""
    from foxglove import messages

    out = {f"foxglove.{name}": getattr(messages, name).get_schema().data
           for name in ("FrameTransforms", "PoseInFrame", "SceneUpdate")}
    files = (_timestamp_file(), _uwsim_file())
    out |= {f"uwsim.{name}": _file_set(*files) for name in _UWSIM_MESSAGES}
    return out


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


@functools.cache
def key(field: int, wire: int) -> bytes:
    """A field's tag (wire type 0 varint, 1 fixed 64-bit, 2 length-delimited); made once per tag
    (per-step fields, e.g. the controller's extra, ask for it every step)."""
    return varint(field << 3 | wire)


def length_delimited(field: int, payload: bytes) -> bytes:
    """A length-delimited field (a string, bytes, a nested message or a packed array)."""
    return key(field, 2) + varint(len(payload)) + payload


def double(field: int, value: float) -> bytes:
    """A double field of a constant value (little-endian, bitwise)."""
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


def _size(items, ts_length: int) -> int:
    """Bytes of ``items`` (bytes, columns, TS and nested messages) for a timestamp field of
    ``ts_length`` bytes."""
    n = 0
    for i in items:
        if isinstance(i, Sub):
            inner = _size(i.items, ts_length)
            n += len(key(i.field, 2) + varint(inner)) + inner
        elif isinstance(i, Var):
            raise ValueError("a per-step string (Var) goes last in a message, outside nested messages")
        else:
            n += ts_length if i is TS else len(i) if isinstance(i, bytes) else 8
    return n


def _flat(items, ts_length: int):
    """The items as bytes, columns and TS, nested messages opened (their headers as bytes)."""
    for i in items:
        if isinstance(i, Sub):
            yield key(i.field, 2) + varint(_size(i.items, ts_length))
            yield from _flat(i.items, ts_length)
        else:
            yield i


class _Plan:
    """Where each byte of the steps' fixed message parts comes from, for a timestamp field of
    ``ts_length`` bytes and numbers of ``columns`` columns: a step's source row is its numbers'
    bytes (8 a column), then its timestamp field, then constants; ``index`` picks the messages'
    bytes from it, ``spans`` cut them into messages and ``strings`` name the Vars each ends with."""

    def __init__(self, topics: dict, ts_length: int, columns: int):
        consts, index, self.spans, self.strings = bytearray(), [], [], []
        stamp, const = 8 * columns, 8 * columns + ts_length
        for items in topics.values():
            fixed = [i for i in items if not isinstance(i, Var)]
            strings = tuple(i.index for i in items if isinstance(i, Var))
            if strings and any(isinstance(i, Var) for i in items[:len(fixed)]):
                raise ValueError("a message's per-step strings (Var) go last")
            start = len(index)
            for item in _flat(fixed, ts_length):
                if item is TS:
                    index += range(stamp, stamp + ts_length)
                elif isinstance(item, bytes):
                    index += range(const + len(consts), const + len(consts) + len(item))
                    consts += item
                else:
                    index += range(8 * item, 8 * item + 8)
            self.spans.append((start, len(index)))
            self.strings.append(strings)
        self.consts = np.frombuffer(bytes(consts), dtype=np.uint8)
        self.index = np.array(index, dtype=np.intp)
        self.source_width = const + len(consts)
        cut = operator.itemgetter(*(slice(a, b) for a, b in self.spans))  # a step's bytes -> its messages
        self.cut = cut if len(self.spans) > 1 else lambda row: (cut(row),)  # (one item: not a tuple)
        self.ending = [(i, s) for i, s in enumerate(self.strings) if s]  # messages ending in strings


_TIMESTAMP_HEADS = [key(1, 2) + varint(n) for n in range(18)]


STAMP_PARTS_KEPT = 4096
"""Encoded seconds and nanoseconds parts a :class:`StepEncoder` keeps, of each."""


class StepEncoder:
    """Encodes the messages of ``topics`` (name -> items: bytes, column ints, TS, Sub, and Vars
    last) for many steps at once from their numbers (K, C), stamps and per-step strings: the steps
    whose timestamp fields have the same length share one gather of all their messages' bytes."""

    def __init__(self, topics: dict):
        self.topics = topics
        self._plans: dict = {}
        self._seconds, self._nanos = {}, {}

    def timestamp(self, ns: int) -> bytes:
        """The encoded ``timestamp`` field (1) of a stamp in nanoseconds (zero parts left out).
        Its parts are kept for reuse, at most ``STAMP_PARTS_KEPT`` of each (stamps on the wall
        clock have a new nanosecond part at every step, and an encoder lives as long as its process)."""
        sec, nsec = divmod(ns, 1_000_000_000)
        s = self._seconds.get(sec)
        if s is None:
            if len(self._seconds) >= STAMP_PARTS_KEPT:
                self._seconds.clear()
            s = self._seconds[sec] = key(1, 0) + varint(sec) if sec else b""
        n = self._nanos.get(nsec)
        if n is None:
            if len(self._nanos) >= STAMP_PARTS_KEPT:
                self._nanos.clear()
            n = self._nanos[nsec] = key(2, 0) + varint(nsec) if nsec else b""
        return _TIMESTAMP_HEADS[len(s) + len(n)] + s + n  # at most 11 + 6 bytes

    def _plan(self, ts_length: int, columns: int) -> _Plan:
        plan = self._plans.get((ts_length, columns))
        if plan is None:
            plan = self._plans[ts_length, columns] = _Plan(self.topics, ts_length, columns)
        return plan

    def encode(self, numbers: np.ndarray, ns: list, strings: list) -> list:
        """Per step, its messages (bytes) in the order of ``topics``. ``numbers``: (K, C) floats;
        ``ns``: K stamps (ns); ``strings``: K tuples of encoded fields, the Vars' values."""
        numbers = np.ascontiguousarray(numbers, dtype="<f8")
        stamps = [self.timestamp(n) for n in ns]
        groups: dict = {}
        for k, ts in enumerate(stamps):
            groups.setdefault(len(ts), []).append(k)
        out = [None] * len(stamps)
        for ts_length, steps in groups.items():
            plan, c = self._plan(ts_length, numbers.shape[1]), 8 * numbers.shape[1]
            source = np.empty((len(steps), plan.source_width), dtype=np.uint8)
            source[:, :c] = numbers[steps].view(np.uint8)
            source[:, c:c + ts_length] = np.frombuffer(b"".join([stamps[k] for k in steps]),
                                                       dtype=np.uint8).reshape(len(steps), ts_length)
            source[:, c + ts_length:] = plan.consts
            fixed, width, cut = source[:, plan.index].tobytes(), len(plan.index), plan.cut
            for k, start in zip(steps, range(0, len(fixed), width)):
                messages = out[k] = list(cut(fixed[start:start + width]))
                for i, names in plan.ending:
                    messages[i] = b"".join([messages[i], *[strings[k][j] for j in names]])
        return out


def fixed_bytes(items: list) -> bytes:
    """Items without columns, TS or Vars (constants and nested messages of constants) as bytes."""
    flat = list(_flat(items, 0))
    if not all(isinstance(i, bytes) for i in flat):
        raise ValueError("fixed_bytes: constants only")
    return b"".join(flat)


_POINT3 = np.dtype([("head", "u1", (3,)), ("x", "<f8"), ("key_y", "u1"), ("y", "<f8"), ("key_z", "u1"), ("z", "<f8")])
"""One foxglove.Point3 as a repeated field 5 of LinePrimitive: tag, length 27, then x, y, z with their tags."""


class LineStripUpdate:
    """foxglove.SceneUpdate messages of one entity ``entity_id`` in ``frame_id`` holding one line
    strip (every field written, the empty repeated ones left out) whose points change per message."""

    def __init__(self, frame_id: str, entity_id: str, rgba, thickness_m: float):
        pose = Sub(2, [vector(1, (0.0, 0.0, 0.0)), vector(2, (0.0, 0.0, 0.0, 1.0))])
        self._line_head = fixed_bytes([key(1, 0) + varint(0), pose, double(3, thickness_m), key(4, 0) + varint(0)])
        self._line_tail = fixed_bytes([vector(6, tuple(map(float, rgba)))])
        self._entity_head = fixed_bytes([length_delimited(2, frame_id.encode()), length_delimited(3, entity_id.encode()),
                                         Sub(4, [key(1, 0) + varint(0), key(2, 0) + varint(0)]),  # lifetime 0: forever
                                         key(5, 0) + varint(0)])  # not frame-locked

    def encode(self, timestamp: bytes, points_m: np.ndarray) -> bytes:
        """The message stamped ``timestamp`` (an encoded field 1) through ``points_m`` ((H, 3), m)."""
        return self.encode_points(timestamp, points_bytes(points_m))

    def encode_points(self, timestamp: bytes, points) -> bytes:
        """The message stamped ``timestamp`` through points already encoded (:func:`points_bytes`;
        bytes or a bytearray), the points copied once (a whole trail runs to thousands)."""
        line_length = len(self._line_head) + len(points) + len(self._line_tail)
        line_field = key(11, 2) + varint(line_length)  # the entity's lines (field 11), this one
        entity_length = len(timestamp) + len(self._entity_head) + len(line_field) + line_length
        return b"".join([key(2, 2), varint(entity_length), timestamp, self._entity_head, line_field,
                         self._line_head, points, self._line_tail])  # the update's entities (field 2)


def points_bytes(points_m: np.ndarray) -> bytes:
    """Points ((H, 3), m) as a LinePrimitive's repeated field 5 (``POINT_BYTES`` bytes each)."""
    points = np.empty(len(points_m), dtype=_POINT3)
    points["head"], points["key_y"], points["key_z"] = (0x2A, 27, 0x09), 0x11, 0x19
    points["x"], points["y"], points["z"] = np.asarray(points_m, dtype=float).reshape(-1, 3).T
    return points.tobytes()


POINT_BYTES = _POINT3.itemsize
"""Bytes of one encoded point of a line strip (:func:`points_bytes`)."""
