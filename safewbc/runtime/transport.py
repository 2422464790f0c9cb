"""Zenoh plumbing shared by the services: sessions, validated pub/sub, liveliness, clean close.

A `Node` is one service's Zenoh session. `node.publisher("state")` stamps and serializes
messages of the topic's model; `node.subscribe("state", callback)` validates every sample
(JSON, schema version, pydantic model, order, age) and drops bad ones with a counted, logged
reason instead of raising — a service never crashes on input. The raw bytes of every valid
sample are passed along so the logger can record exactly what crossed the wire.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Callable

import zenoh
from pydantic import BaseModel, ConfigDict, ValidationError

from schemas import SCHEMA_VERSION, TOPICS, Header, key, liveliness_key

from .streams import RESYNC_AFTER, StreamGuard

log = logging.getLogger("safewbc.runtime.transport")
MAX_SAMPLE_BYTES = 256 * 1024  # a state is ~3 kB, the run configuration ~20 kB (see also security.py)


class _Envelope(BaseModel):
    """Any message, read for its header only (pass-through logging)."""

    model_config = ConfigDict(extra="ignore")
    header: Header


def zenoh_config(
    mode: str = "peer",
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A Zenoh config: from a file (json5) if given, else loopback peers without multicast scouting."""
    if config_file is not None:
        return zenoh.Config.from_file(str(config_file))
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(listen or []))
    cfg.insert_json5("connect/endpoints", json.dumps(connect or []))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


class Node:
    """One service's Zenoh session with validated publishers and subscribers."""

    def __init__(self, name: str, robot: str, config: zenoh.Config, drop_when_congested: bool = False):
        """`drop_when_congested` (realtime runs): periodic streams are published with congestion
        control DROP, so a receiver that stops reading loses samples instead of blocking this
        sender. Otherwise (lockstep) everything blocks: every sample is delivered and a hung
        receiver pauses the simulation instead (robot time does not advance meanwhile)."""
        self.name, self.robot = name, robot
        self.drop_when_congested = drop_when_congested
        self.session = zenoh.open(config)
        self.rejected: Counter = Counter()
        self.stats: dict = {}  # service-specific counters reported in the stop event
        self.rss0_kb: int | None = None  # resident memory after start-up (set by service_main)
        self.cpu0_s: float | None = None  # the process's CPU time after start-up (service_main)
        self._seq: dict[str, int] = {}
        self.last_t = 0.0  # the newest robot time this node published about (its log records')
        self._streams = StreamGuard()  # per-sender sequence and robot-time continuity
        self._lock = threading.Lock()
        self._undeclare: list = []
        self._token = None
        self._closed = False

    # --- publishing --------------------------------------------------------------------
    def header(self, topic: str, t: float) -> Header:
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self.last_t = max(self.last_t, float(t))
        return Header(seq=seq, stamp_ns=time.time_ns(), t=max(0.0, float(t)), source=self.name)

    def publisher(self, topic: str) -> "Pub":
        if topic not in TOPICS:
            raise KeyError(f"unknown topic {topic!r}; registry: {sorted(TOPICS)}")
        drop = TOPICS[topic].lossy or (self.drop_when_congested and TOPICS[topic].periodic)
        congestion = zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK
        pub = self.session.declare_publisher(
            key(self.robot, topic), congestion_control=congestion, express=True
        )
        self._undeclare.append(pub)
        return Pub(self, topic, pub)

    # --- subscribing -------------------------------------------------------------------
    def subscribe(
        self, topic: str, callback: Callable, *, check_order: bool = True, max_age_s: float | None = None
    ):
        """Validated subscription: `callback(msg, raw_bytes)` for each good sample."""
        spec = TOPICS[topic]
        model = spec.model

        def on_sample(sample: zenoh.Sample) -> None:
            raw = sample.payload.to_bytes()
            msg = self.validate(topic, model, raw, check_order, max_age_s)
            if msg is not None:
                try:
                    callback(msg, raw)
                except Exception:  # a handler bug must not kill the Zenoh thread silently
                    log.exception("%s: handler for %s failed", self.name, topic)
                    self.rejected["handler_error"] += 1

        sub = self.session.declare_subscriber(key(self.robot, topic), on_sample)
        self._undeclare.append(sub)
        return sub

    def inbox(self, key_expr: str, capacity: int) -> "Inbox":
        """Unvalidated subscription whose samples wait in Zenoh's own ring buffer until the
        caller drains them (the logger: no Python thread wakes per sample; a full ring drops
        the oldest samples instead of blocking the publishers)."""
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(capacity))
        self._undeclare.append(sub)
        return Inbox(sub)

    def poller(self, topic: str, capacity: int = 8) -> "Poller":
        """Validated subscription read by polling: samples wait in Zenoh's ring buffer (filled by
        Zenoh's receiving thread; no Python thread wakes, no GIL is taken per sample) until
        `Poller.newest()` validates them. For a loop that spins instead of sleeping."""
        return Poller(self, topic, self.inbox(key(self.robot, topic), capacity))

    def validate(
        self, topic: str, model, raw: bytes, check_order: bool = True, max_age_s: float | None = None
    ):
        """The message, or None after counting and logging why it was dropped."""
        msg, reason, detail = self.check(topic, model, raw, check_order, max_age_s)
        if msg is None:
            return self._drop(topic, reason, detail)
        return msg

    def check(self, topic: str, model, raw: bytes, check_order: bool = True, max_age_s: float | None = None):
        """(message, None, None) for a good sample, else (None, reason, detail); counts nothing.

        Fast path: one `model_validate_json` (pydantic's own JSON parser: 8 µs for a RobotState
        against 32 µs for json.loads + model_validate, benchmarks/loop_probes.py). Only a sample
        that fails it is parsed again, to name the reason (malformed / wrong_version / wrong_schema)."""
        if len(raw) > MAX_SAMPLE_BYTES:  # before parsing: a 13 MB sample took 253 ms to validate
            return None, "too_large", f"{len(raw)} bytes > {MAX_SAMPLE_BYTES}"
        try:
            msg = model.model_validate_json(raw)
        except ValidationError:
            return (None, *self._why_invalid(model, raw))
        h = msg.header
        if check_order:
            with self._lock:
                resyncs = self._streams.resyncs
                why = self._streams.check(topic, h.source, h.seq, h.t, TOPICS[topic].robot_clock)
                resynced = self._streams.resyncs > resyncs
                if resynced:
                    self.stats["stream_resyncs"] = self._streams.resyncs
            if why is not None:
                return None, *why
            if resynced:
                log.warning(
                    "%s: %s from %r re-baselined at seq %d, t %.6g s after %d consistent refused samples",
                    self.name, topic, h.source, h.seq, h.t, RESYNC_AFTER,
                )  # fmt: skip
        if max_age_s is not None:
            age = (time.time_ns() - h.stamp_ns) * 1e-9
            if age > max_age_s:
                return None, "stale", f"{age * 1e3:.1f} ms old"
        return msg, None, None

    @staticmethod
    def _why_invalid(model, raw: bytes) -> tuple[str, str]:
        """(reason, detail) for a sample that failed validation against `model`."""
        try:
            obj = json.loads(raw)
        except (ValueError, UnicodeDecodeError):
            return "malformed", "not JSON"
        if not isinstance(obj, dict) or not isinstance(obj.get("header"), dict):
            return "wrong_schema", "no header"
        version = obj["header"].get("schema_version")
        if version != SCHEMA_VERSION:
            return "wrong_version", f"schema_version {version!r} != {SCHEMA_VERSION}"
        try:
            model.model_validate(obj)
        except ValidationError as e:
            first = e.errors()[0]
            return "wrong_schema", f"{'.'.join(map(str, first['loc']))}: {first['msg']}"
        return "wrong_schema", "not valid as JSON of this model"  # valid as a Python object only

    def check_header(self, raw: bytes):
        """Light check for pass-through (logging): valid JSON with a valid current-version header
        (the rest of the message is parsed, not validated). Returns (Header, None) or
        (None, "reason: detail")."""
        if len(raw) > MAX_SAMPLE_BYTES:
            return None, f"too_large: {len(raw)} bytes > {MAX_SAMPLE_BYTES}"
        try:
            return _Envelope.model_validate_json(raw).header, None
        except ValidationError:
            reason, detail = self._why_invalid(_Envelope, raw)
            return None, f"{reason}: {detail}"

    def drop(self, topic: str, reason: str, detail: str) -> None:
        """Count and log a dropped input (also for checks done by the service itself)."""
        return self._drop(topic, reason, detail)

    def _drop(self, topic: str, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] += 1
            n = self.rejected[reason]
        if n <= 5 or n % 1000 == 0:
            log.warning("%s: dropped %s message (%s: %s) [%d so far]", self.name, topic, reason, detail, n)
        return None

    def stop_when_run_ends(self, stop: threading.Event, grace_s: float = 0.5) -> None:
        """Set `stop` `grace_s` after the sim announces the end of the run (`events` done)."""

        def on_event(msg, _raw):
            if msg.service == "sim" and msg.event == "done":
                threading.Timer(grace_s, stop.set).start()

        self.subscribe("events", on_event, check_order=False)

    # --- liveliness --------------------------------------------------------------------
    def announce(self) -> None:
        """Declare this service's liveliness token (after its subscribers, so peers that see it
        can rely on those subscriptions)."""
        self._token = self.session.liveliness().declare_token(liveliness_key(self.robot, self.name))

    def watch_liveliness(self, callback: Callable[[str, bool], None]):
        """`callback(service, alive)` for every token appearing/disappearing (and those present)."""
        prefix = liveliness_key(self.robot, "")

        def on_sample(sample: zenoh.Sample) -> None:
            service = str(sample.key_expr)[len(prefix) :]
            callback(service, sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(prefix + "*", on_sample, history=True)
        self._undeclare.append(sub)
        return sub

    # --- shutdown ----------------------------------------------------------------------
    def close(self) -> None:
        """Undeclare everything and close the session (a session left open can hang the exit)."""
        if self._closed:
            return
        self._closed = True
        for ent in reversed(self._undeclare):
            try:
                ent.undeclare()
            except Exception:  # already gone
                pass
        if self._token is not None:
            try:
                self._token.undeclare()
            except Exception:
                pass
        self.session.close()


class Inbox:
    """Samples of a ring-buffered subscription, drained in arrival order."""

    def __init__(self, sub):
        self.sub = sub

    def drain(self, limit: int = 100_000):
        """(key expression, raw bytes) of every sample waiting now (at most `limit`)."""
        for _ in range(limit):
            sample = self.sub.try_recv()
            if sample is None:
                return
            yield str(sample.key_expr), sample.payload.to_bytes()


class Poller:
    """A polled, validated subscription (see `Node.poller`)."""

    def __init__(self, node: Node, topic: str, inbox: Inbox):
        self.node, self.topic, self.inbox = node, topic, inbox
        self.model = TOPICS[topic].model

    def newest(self):
        """The newest good message waiting, or None; every waiting sample is validated (a bad one
        is counted and logged like a callback subscription's) and the older good ones skipped."""
        newest = None
        for _key, raw in self.inbox.drain():
            msg = self.node.validate(self.topic, self.model, raw)
            if msg is not None:
                newest = msg
        return newest


class Pub:
    def __init__(self, node: Node, topic: str, pub):
        self.node, self.topic, self.pub = node, topic, pub
        self.model = TOPICS[topic].model

    def wait_matched(self, timeout_s: float) -> bool:
        """True once a subscriber matches this key (a new session learns the others' routes
        after it opens; what it publishes before that reaches no one)."""
        deadline = time.monotonic() + timeout_s
        while not self.pub.matching_status.matching:  # (the status object itself is always truthy)
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def put(self, t: float, **fields) -> bytes:
        msg = self.model(header=self.node.header(self.topic, t), **fields)
        raw = msg.model_dump_json().encode()
        self.pub.put(raw)
        return raw
