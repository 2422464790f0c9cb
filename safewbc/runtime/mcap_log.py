"""MCAP logging of everything on the wire, readable by Foxglove without conversion.

Every topic of the registry gets a channel named by its Zenoh key expression, message encoding
`json` and a `jsonschema` schema generated from its pydantic model; the payload is the raw bytes
as received. Samples that fail validation go to `<prefix>/_rejected` wrapped as JSON (reason +
base64 payload), so the file always decodes.

Crash safety: the file is written in small chunks (`chunk_bytes`); every `flush_s` seconds the
current chunk is closed and the file flushed to the OS, so a crash of any other service leaves
the log intact up to that moment, and a SIGKILL of the logger itself loses at most the last
chunk (and at most `flush_s` of data). Such a file has no summary/footer; `recover()`
(`safewbc recover in.mcap out.mcap`) rebuilds a valid file from every complete chunk.
"""

from __future__ import annotations

import base64
import json
import threading
import time
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from schemas import TOPICS, key

REJECTED_SCHEMA = {
    "title": "RejectedSample",
    "type": "object",
    "properties": {
        "key": {"type": "string"},
        "reason": {"type": "string"},
        "payload_b64": {"type": "string"},
    },
}


class McapLogger:
    """Thread-safe MCAP writer for one robot's topics."""

    def __init__(self, path: str | Path, robot: str, chunk_bytes: int = 64 * 1024, flush_s: float = 0.2):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # buffered: the mcap Writer breaks on a raw (unbuffered) file
        self._w = Writer(self._file, chunk_size=chunk_bytes, compression=CompressionType.ZSTD)
        self._w.start(profile="", library="safewbc")
        self._lock = threading.Lock()
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        for name, topic in TOPICS.items():
            sid = self._w.register_schema(
                topic.model.__name__, "jsonschema", json.dumps(topic.model.model_json_schema()).encode()
            )
            k = key(robot, name)
            self.channels[k] = self._w.register_channel(k, "json", sid, {"model": topic.model.__name__})
        sid = self._w.register_schema("RejectedSample", "jsonschema", json.dumps(REJECTED_SCHEMA).encode())
        self.rejected_channel = self._w.register_channel(key(robot, "_rejected"), "json", sid)
        self._closed = False
        self._flush_s = flush_s
        self._flusher = threading.Thread(target=self._flush_loop, daemon=True)
        self._flusher.start()

    def write(self, key_expr: str, raw: bytes, publish_ns: int | None = None, seq: int = 0) -> None:
        now = time.time_ns()
        with self._lock:
            if self._closed:
                return
            ch = self.channels.get(key_expr)
            self._w.add_message(ch, now, raw, publish_ns or now, seq)
            self.counts[key_expr] = self.counts.get(key_expr, 0) + 1

    def write_rejected(self, key_expr: str, raw: bytes, reason: str) -> None:
        data = json.dumps(
            {"key": key_expr, "reason": reason, "payload_b64": base64.b64encode(raw).decode()}
        ).encode()
        now = time.time_ns()
        with self._lock:
            if self._closed:
                return
            self._w.add_message(self.rejected_channel, now, data, now, 0)
            self.counts["_rejected"] = self.counts.get("_rejected", 0) + 1

    def metadata(self, name: str, data: dict[str, str]) -> None:
        with self._lock:
            if not self._closed:
                self._w.add_metadata(name, data)

    def _flush_loop(self) -> None:
        while True:
            time.sleep(self._flush_s)
            with self._lock:
                if self._closed:
                    return
                self._w.flush()

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._w.finish()
            self._file.close()


MCAP_MAGIC = b"\x89MCAP0\r\n"


class LogError(ValueError):
    """A file that is missing, unreadable or not an MCAP log."""


def read_records(path: str | Path):
    """(schemas, channels, messages) of every complete record, tolerating a truncated file;
    LogError when the file is missing, unreadable or not MCAP at all."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    path = Path(path)
    try:
        f = open(path, "rb")
    except OSError as e:
        raise LogError(f"cannot read {path}: {e.strerror or e}") from e
    with f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise LogError(f"{path} is not an MCAP log (no MCAP magic at its start)")
        f.seek(0)
        try:
            for rec in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
        except (McapError, EOFError, ValueError, OSError):
            pass  # truncated tail: keep what was complete
    return schemas, channels, messages


def recover(src: str | Path, dst: str | Path) -> dict:
    """Rewrite every complete chunk of a (possibly truncated) MCAP into a valid file."""
    schemas, channels, messages = read_records(src)
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="safewbc-recover")
        sid_map = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in schemas.items()}
        cid_map = {
            cid: w.register_channel(
                c.topic, c.message_encoding, sid_map.get(c.schema_id, 0), dict(c.metadata)
            )
            for cid, c in channels.items()
        }
        n = 0
        for m in messages:
            if m.channel_id in cid_map:
                w.add_message(cid_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
                n += 1
        w.finish()
    return {"messages": n, "channels": len(cid_map), "schemas": len(sid_map)}


def messages_by_topic(path: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log_time_ns, raw bytes)] in file order (works on truncated files too)."""
    _, channels, messages = read_records(path)
    out: dict[str, list] = {}
    for m in messages:
        ch = channels.get(m.channel_id)
        if ch is not None:
            out.setdefault(ch.topic, []).append((m.log_time, m.data))
    return out
