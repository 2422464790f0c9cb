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

Rotation (`rotate_bytes`): when a file reaches the size, it is finished (valid on its own, with
its summary) and the log goes on in the next one: `run.mcap`, `run-0001.mcap`, `run-0002.mcap`,
... Each file starts with the schemas, the channels, the metadata and the sticky messages (the run
configuration), so `safewbc report` reads any one of them alone, or the whole set from the first
file or the directory (`log_files`). The writer's indexes are per file: memory stays bounded.
The chunk index (one record per chunk, kept until the file is finished) is held as its serialized
bytes (`PackedChunkIndex`: 80-odd bytes a chunk) instead of one Python record object per chunk.

Beside the wire, the log carries what Foxglove draws (`viz_channels`: e.g. `<prefix>/viz/transforms`
as `foxglove.FrameTransforms`), in Foxglove's own protobuf schemas (foxglove-sdk), written by the
monitor from the states it checks (`write_viz`).

Log time: each message's log time is `clock()` when it is written (the wall clock, or what the
caller sets: the monitor gives robot time in lockstep runs, so playback runs at the robot's speed).

Write errors (a full disk): the logger stops writing, keeps the error in `error` (the monitor
reports it on `safety/status`) and never raises into its caller: losing the log must not stop
the safety checks or the robot.
"""

from __future__ import annotations

import base64
import json
import logging
import re
import threading
import time
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from schemas import TOPICS, key

log = logging.getLogger("safewbc.runtime.mcap_log")
STICKY_TOPICS = ("config",)  # repeated at the start of every rotated file, read back once

REJECTED_SCHEMA = {
    "title": "RejectedSample",
    "type": "object",
    "properties": {
        "key": {"type": "string"},
        "reason": {"type": "string"},
        "payload_b64": {"type": "string"},
    },
}


class PackedChunkIndex:
    """The Writer's list of chunk-index records, kept as their serialized bytes in one buffer.

    `mcap.writer.Writer` appends one `ChunkIndex` object per chunk (a dataclass, a dict, ten ints)
    and, when the file is finished, writes each into the summary with `index.write(builder)`; at
    500 Hz a file gathers thousands of chunks a minute, and those objects were the monitor's
    growing memory (benchmarks/results/robustness-history.md). Here each record is serialized as
    it is appended, and iterating yields one object that writes them all: the same bytes."""

    def __init__(self):
        self._records = bytearray()
        self._builder = RecordBuilder()

    def append(self, index: ChunkIndex) -> None:
        index.write(self._builder)
        self._records += self._builder.end()

    def __iter__(self):
        if self._records:
            yield self

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self._records)


def _pack_chunk_index(writer: Writer) -> None:
    """Replace the writer's chunk-index list by a `PackedChunkIndex` (before its first chunk)."""
    attr = "_Writer__chunk_indices"
    if not isinstance(getattr(writer, attr, None), list) or getattr(writer, attr):
        raise RuntimeError(
            "mcap.writer.Writer no longer keeps its chunk indices in an empty list "
            f"`{attr}` at start: update safewbc.runtime.mcap_log.PackedChunkIndex for this mcap version"
        )
    setattr(writer, attr, PackedChunkIndex())


class McapLogger:
    """Thread-safe MCAP writer for one robot's topics (rotating by size, see the module doc)."""

    def __init__(
        self,
        path: str | Path,
        robot: str,
        chunk_bytes: int = 64 * 1024,
        flush_s: float = 0.2,
        rotate_bytes: int | None = None,
        sticky_topics: tuple[str, ...] = STICKY_TOPICS,
        viz_channels: dict[str, type] | None = None,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.robot, self.chunk_bytes, self.rotate_bytes = robot, chunk_bytes, rotate_bytes
        self.sticky_keys = {key(robot, t) for t in sticky_topics}
        self._sticky: dict[str, tuple[bytes, int, int]] = {}  # key -> the newest (raw, publish_ns, seq)
        self._metadata: list[tuple[str, dict]] = []
        self.viz = dict(viz_channels or {})  # topic under the robot's prefix -> foxglove message class
        self.clock = time.time_ns  # the log time of what is written now (module doc)
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self.files: list[Path] = []
        self.error: str | None = None  # the write error that stopped the logging
        self._closed = False
        with self._lock:
            self._guarded(lambda: self._open(self.path))
        self._flush_s = flush_s
        self._flusher = threading.Thread(target=self._flush_loop, daemon=True)
        self._flusher.start()

    def _open(self, path: Path) -> None:
        """Start a file: schemas, channels, then what every file repeats (metadata, sticky messages)."""
        self._file = open(path, "wb")  # buffered: the mcap Writer breaks on a raw (unbuffered) file
        self.files.append(path)
        # no per-message index records: readers find messages through the chunk index and read
        # whole chunks anyway, and the writer keeps every chunk's message offsets in memory until
        # the file is finished
        self._w = Writer(
            self._file,
            chunk_size=self.chunk_bytes,
            compression=CompressionType.ZSTD,
            index_types=IndexType.CHUNK | IndexType.ATTACHMENT | IndexType.METADATA,
        )
        _pack_chunk_index(self._w)
        self._w.start(profile="", library="safewbc")
        self.channels: dict[str, int] = {}
        for name, topic in TOPICS.items():
            sid = self._w.register_schema(
                topic.model.__name__, "jsonschema", json.dumps(topic.model.model_json_schema()).encode()
            )
            k = key(self.robot, name)
            self.channels[k] = self._w.register_channel(k, "json", sid, {"model": topic.model.__name__})
        sid = self._w.register_schema("RejectedSample", "jsonschema", json.dumps(REJECTED_SCHEMA).encode())
        self.rejected_channel = self._w.register_channel(key(self.robot, "_rejected"), "json", sid)
        for name, cls in self.viz.items():
            schema = cls.get_schema()
            sid = self._w.register_schema(schema.name, schema.encoding, bytes(schema.data))
            self.channels[key(self.robot, name)] = self._w.register_channel(
                key(self.robot, name), schema.encoding, sid
            )
        for name, data in self._metadata:
            self._w.add_metadata(name, data)
        now = self.clock()
        for k, (raw, publish_ns, seq) in self._sticky.items():
            self._w.add_message(self.channels[k], now, raw, publish_ns, seq)

    def _guarded(self, action) -> None:
        """Under the lock: run a write; on an OS error stop logging for good, loudly."""
        if self._closed or self.error is not None:
            return
        try:
            action()
        except OSError as e:
            where = self.files[-1] if self.files else self.path
            self.error = f"logging stopped: {e.strerror or e} ({where})"
            log.error("MCAP %s", self.error)
            try:
                self._file.close()
            except (OSError, AttributeError):  # the buffer cannot be flushed; or it never opened
                pass

    def _rotate_if_full(self) -> None:
        if self.rotate_bytes is not None and self._file.tell() >= self.rotate_bytes:
            self._w.finish()
            self._file.close()
            nxt = self.path.with_name(f"{self.path.stem}-{len(self.files):04d}{self.path.suffix}")
            self._open(nxt)

    def write_viz(self, name: str, message) -> None:
        """A Foxglove message on one of `viz_channels` (encoded with its own schema)."""
        self.write(key(self.robot, name), message.encode())

    def write(self, key_expr: str, raw: bytes, publish_ns: int | None = None, seq: int = 0) -> None:
        now = self.clock()
        with self._lock:
            if key_expr in self.sticky_keys:
                self._sticky[key_expr] = (raw, publish_ns or now, seq)

            def add():
                self._w.add_message(self.channels.get(key_expr), now, raw, publish_ns or now, seq)
                self.counts[key_expr] = self.counts.get(key_expr, 0) + 1
                self._rotate_if_full()

            self._guarded(add)

    def write_rejected(self, key_expr: str, raw: bytes, reason: str) -> None:
        data = json.dumps(
            {"key": key_expr, "reason": reason, "payload_b64": base64.b64encode(raw).decode()}
        ).encode()
        now = self.clock()
        with self._lock:

            def add():
                self._w.add_message(self.rejected_channel, now, data, now, 0)
                self.counts["_rejected"] = self.counts.get("_rejected", 0) + 1

            self._guarded(add)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        with self._lock:
            self._metadata.append((name, data))
            self._guarded(lambda: self._w.add_metadata(name, data))

    def _flush_loop(self) -> None:
        while True:
            time.sleep(self._flush_s)
            with self._lock:
                if self._closed:
                    return
                self._guarded(self._w.flush)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return

            def finish():
                self._w.finish()
                self._file.close()

            self._guarded(finish)
            self._closed = True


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


def log_files(path: str | Path) -> list[Path]:
    """The files of a log: a directory -> its `run.mcap` set; the first file of a rotated set
    (`run.mcap`) -> it and its `run-NNNN.mcap` successors in order; any other file -> itself."""
    path = Path(path)
    if path.is_dir():
        path = path / "run.mcap"
    pattern = re.compile(re.escape(path.stem) + r"-(\d{4})" + re.escape(path.suffix) + "$")
    rest = sorted(
        (p for p in path.parent.glob(f"{path.stem}-*{path.suffix}") if pattern.match(p.name)),
        key=lambda p: p.name,
    )
    return [path, *rest]


def messages_by_topic(path: str | Path) -> dict[str, list[tuple[int, bytes]]]:
    """topic -> [(log_time_ns, raw bytes)] in file order, over the log's files (`log_files`;
    works on truncated files too). A sticky message repeated at the start of each rotated file
    (the run configuration) is kept once per distinct content."""
    out: dict[str, list] = {}
    seen_sticky: set[tuple[str, bytes]] = set()
    for f in log_files(path):
        _, channels, messages = read_records(f)
        for m in messages:
            ch = channels.get(m.channel_id)
            if ch is None:
                continue
            if ch.topic.rsplit("/", 1)[-1] in STICKY_TOPICS:
                if (ch.topic, m.data) in seen_sticky:
                    continue
                seen_sticky.add((ch.topic, m.data))
            out.setdefault(ch.topic, []).append((m.log_time, m.data))
    return out
