"""Reading run.mcap back: every reader in uwsim goes through :func:`read_messages` or
:func:`decoder`, which decode each channel by its encoding (JSON, or protobuf from the schema's
embedded FileDescriptorSet).

A protobuf message comes back as the dict its JSON form had: field names as keys, repeated
fields as lists, nested messages as dicts, enums as their numbers, a ``google.protobuf.Timestamp``
or ``Duration`` as ``{"sec", "nsec"}`` (as Foxglove's JSON schemas spell them). ``uwsim.ControllerInfo`` is given back as before its
encoding changed: ``predicted_eta`` as rows of eta (None when the controller predicted none) and
``extra`` as the JSON object it holds; its cost is NaN where the controller has none.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path


def message_class(schema_name: str, schema_data: bytes):
    """The protobuf message class of ``schema_name`` from its serialised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def to_dict(message) -> dict:
    """A protobuf message as its JSON form (see the module docstring); every field, set or not."""
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.message_type is None:
            out[field.name] = list(value) if field.is_repeated else value
        elif field.is_repeated:
            out[field.name] = [_nested(v) for v in value]
        else:
            out[field.name] = _nested(value)
    return out


def _nested(message):
    if message.DESCRIPTOR.full_name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
        return {"sec": message.seconds, "nsec": message.nanos}
    return to_dict(message)


def _controller_info(msg: dict) -> dict:
    """uwsim.ControllerInfo in its JSON form: predicted rows (or None) and extra as an object."""
    flat, width = msg.pop("predicted_eta"), msg.pop("predicted_eta_width") or 1
    msg["predicted_eta"] = [flat[i:i + width] for i in range(0, len(flat), width)] if flat else None
    msg["extra"] = json.loads(msg["extra"]) if msg["extra"] else {}
    return msg


_VIEWS = {"uwsim.ControllerInfo": _controller_info}


def decoder(message_encoding: str, schema_name: str, schema_data: bytes) -> Callable[[bytes], dict]:
    """A function from a message's bytes to its dict, for a channel's encoding and schema."""
    if message_encoding == "json":
        return json.loads
    if message_encoding != "protobuf":
        raise ValueError(f"{schema_name}: cannot read message encoding {message_encoding!r} "
                         "(run.mcap holds json and protobuf)")
    cls, view = message_class(schema_name, schema_data), _VIEWS.get(schema_name)
    if view is None:
        return lambda data: to_dict(cls.FromString(data))
    return lambda data: view(to_dict(cls.FromString(data)))


def read_messages(path: Path, topics: list | None = None, *, log_time_order: bool = True
                  ) -> Iterator[tuple[str, int, dict]]:
    """(topic, log time ns, message) of each message in the MCAP file ``path`` on ``topics`` (all
    when None), in log-time order or, with ``log_time_order=False``, in the file's order."""
    from mcap.reader import make_reader

    decoders: dict = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=topics, log_time_order=log_time_order):
            decode = decoders.get(channel.id)
            if decode is None:
                decode = decoders[channel.id] = decoder(channel.message_encoding, schema.name if schema else "",
                                                        schema.data if schema else b"")
            yield channel.topic, message.log_time, decode(message.data)
