"""``uwsim repair RUN``: get back the records of a run that was killed outright (SIGKILL, power loss).

Such a run leaves ``run.mcap`` without its summary and footer (``mcap.reader.make_reader``
refuses it; the streaming reader reads every complete chunk), ``run.rrd`` without its
footer (``RrdReader.store()`` refuses it; ``.stream()`` reads every complete message),
``summary.json`` saying ``"running"`` and the run folder's lock. Repair rewrites both
records complete and indexed from everything readable, keeps the originals beside them
(``run.mcap.partial``, ``run.rrd.partial``), writes ``summary.json`` with
``"status": "killed"`` and what was recovered, and removes the lock.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path

from ..errors import ConfigError
from .runfolder import LOCK_NAME, lock_owner, write_json_atomic

FINISHED = ("completed", "interrupted", "diverged", "controller_error", "error")
"""Statuses of a run that ended by itself: its records were closed, nothing to repair."""


def repair_run(run_dir: Path) -> dict:
    """Repair the killed run in ``run_dir``; returns ``{"message", "mcap", "rrd"}``.

    Raises ConfigError when ``run_dir`` is not a run folder or its run is still running.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"no run folder at {run_dir}", field="run")
    owner = lock_owner(run_dir)
    if owner is not None and owner["alive"] is not False:
        where = f" (pid {owner['pid']} on {owner['host']})" if owner["pid"] is not None else ""
        raise ConfigError(f"{run_dir} belongs to a run that may still be running{where}; stop it first",
                          field="run")
    summary = _read_summary(run_dir / "summary.json")
    if summary.get("status") in FINISHED + ("killed",) and owner is None:
        return {"message": f"nothing to repair: the run in {run_dir} has status {summary['status']}",
                "mcap": None, "rrd": None}
    mcap = _repair_mcap(run_dir / "run.mcap")
    rrd = _repair_rrd(run_dir / "run.rrd")
    summary.update(status="killed", message=_killed_message(mcap), stopped_by="SIGKILL or another hard stop",
                   repair={"mcap": mcap, "rrd": rrd})
    metrics = summary.setdefault("metrics", {})
    if mcap and mcap["last_sim_time_s"] is not None:
        metrics["sim_time_s"] = mcap["last_sim_time_s"]
    write_json_atomic(run_dir / "summary.json", summary, indent=2, allow_nan=False)
    (run_dir / LOCK_NAME).unlink(missing_ok=True)
    return {"message": f"repaired {run_dir}: {summary['message']}", "mcap": mcap, "rrd": rrd}


def _read_summary(path: Path) -> dict:
    """The summary as written (``"running"`` from the start of a run), or {} when unreadable."""
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return summary if isinstance(summary, dict) else {}


def _killed_message(mcap: dict | None) -> str:
    if mcap is None:
        return "killed before any MCAP record was written"
    t = mcap["last_sim_time_s"]
    return (f"killed; {mcap['messages']} MCAP messages recovered"
            + (f", up to t = {t:.3f} s" if t is not None else ""))


def _source(path: Path) -> Path | None:
    """The file to recover from: the record, or its ``.partial`` copy left by an interrupted repair."""
    partial = path.with_name(path.name + ".partial")
    if path.is_file():
        return path
    return partial if partial.is_file() else None


def _keep_original(path: Path, repaired: Path) -> None:
    """Keep the original beside (``.partial``), then put the repaired file in its place."""
    partial = path.with_name(path.name + ".partial")
    if path.is_file():
        os.replace(path, partial)
    os.replace(repaired, path)


def _mcap_indexed_count(path: Path) -> int | None:
    """Messages in an MCAP file with its summary section, or None when make_reader cannot read it."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:  # the reader's errors for a cut file are many kinds (EndOfFile, length limits...)
        return None
    return None if summary is None or summary.statistics is None else summary.statistics.message_count


def _repair_mcap(path: Path) -> dict | None:
    """Rewrite every message the streaming reader recovers, with its schema and channel."""
    source = _source(path)
    if source is None:
        return None
    if source == path and (count := _mcap_indexed_count(path)) is not None:
        return {"rewritten": False, "messages": count, "per_topic": None, "last_sim_time_s": None,
                "stopped_reading": None}
    tmp = path.with_name(path.name + ".repairing")
    with open(source, "rb") as f, open(tmp, "wb") as out:
        result = _copy_mcap(f, out)
    _keep_original(path, tmp)
    return {"rewritten": True, **result}


def _copy_mcap(f, out) -> dict:
    """Stream ``f``'s records into a new MCAP writer on ``out`` until the first unreadable byte."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import Writer

    writer = Writer(out)
    writer.start(profile="", library="uwsim repair")
    schemas, channels, per_topic, topics = {}, {}, Counter(), {}
    last_state, state_channel, stopped, read = None, None, None, {}  # read: schema id -> its record
    try:
        for record in StreamReader(f).records:
            if isinstance(record, Schema):
                schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                read[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = writer.register_channel(record.topic, record.message_encoding,
                                                              schemas.get(record.schema_id, 0), record.metadata)
                topics[record.id] = record.topic
                if record.topic == "/uwsim/state":
                    state_channel = record
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(channels[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                per_topic[topics[record.channel_id]] += 1
                if topics[record.channel_id] == "/uwsim/state":
                    last_state = record
    except Exception as exc:  # the cut end: an incomplete record or chunk
        stopped = f"{type(exc).__name__} {exc}".strip()
    writer.finish()
    return {"messages": sum(per_topic.values()), "per_topic": dict(per_topic),
            "last_sim_time_s": None if last_state is None else _sim_time(last_state, state_channel, read),
            "stopped_reading": stopped}


def _sim_time(state, channel, schemas: dict) -> float:
    """The sim time (s) of a /uwsim/state message: its ``t`` (its log time is the wall clock with
    ``[outputs] time = "wall"``), decoded by its channel's encoding and schema (``schemas``: id ->
    Schema record); its log time when it cannot be read."""
    from .records_read import decoder

    schema = schemas.get(channel.schema_id)
    try:
        decode = decoder(channel.message_encoding, schema.name if schema else "", schema.data if schema else b"")
        return float(decode(state.data)["t"])
    except Exception:  # JSON, protobuf or a missing schema: an unreadable message
        return state.log_time / 1e9


def _repair_rrd(path: Path) -> dict | None:
    """Rewrite the Rerun recording (and its blueprint) with ``rerun rrd merge``, which reads every
    complete message of a file without a footer and writes one with it."""
    source = _source(path)
    if source is None:
        return None
    from rerun.chunk import RrdReader

    if source == path and _rrd_indexed(path):
        return {"rewritten": False, "error": None}
    tmp = path.with_name(path.name + ".repairing")
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "merge", "--continue-on-error", str(source),
                           "-o", str(tmp)], capture_output=True, text=True)
    if done.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        return {"rewritten": False, "error": f"rerun rrd merge failed ({done.returncode}): {last}; "
                                             f"RrdReader('{path.name}').stream() still reads it"}
    _keep_original(path, tmp)
    entities = RrdReader(str(path)).store().schema().entity_paths()
    return {"rewritten": True, "error": None, "entities": len(entities)}


def _rrd_indexed(path: Path) -> bool:
    """Whether ``RrdReader.store()`` opens the file (it needs the footer a closed recording has)."""
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():  # a file without a footer warns as it opens, then refuses
            warnings.simplefilter("ignore")
            RrdReader(str(path)).store()
    except Exception:  # RuntimeError for no footer; other kinds for other damage
        return False
    return True
