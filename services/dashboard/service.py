"""The live dashboard: the run as Foxglove shows it, served over the Foxglove WebSocket protocol
(foxglove-sdk) while it happens, realtime or lockstep, local or remote (`ws://HOST:PORT`).

It joins Zenoh like any other service and only reads: the gateway's states, the wbc's diagnostics,
the monitor's status and e-stops, the gateway's status, events and every service's log records.
It serves the channels of the MCAP log under the same names, so the shipped layout
(`deploy/foxglove/<robot>-layout.json`) works live as it does on a file:
- `viz/transforms`, `viz/joints`, `viz/safety` at `viz_hz` of robot time (decimated from the
  states; the overlay is the monitor's own computation, `safewbc.safety.state_checks`, run here on
  the states drawn), `viz/scene` (the geometry: again to each client that subscribes), `viz/log`;
- the wire's JSON messages, as received and validated: `safety/status`, `safety/estop`,
  `gateway/status`, `events`, `config`, `log` (every sample), `diagnostics` (at `plot_hz`).
Each channel's metadata states its rate. Clients cannot publish (no capability is granted): the
dashboard can never command the robot. With `tls_cert` and `tls_key` it serves `wss://` only
(confidentiality and the server's identity; a viewer is not authenticated); a viewer slower than
the stream loses its oldest messages (foxglove-sdk's per-client backlog), never the dashboard's
loop. The log time is robot time from the start in lockstep (the server's time follows it) and the
wall clock in realtime.

It never slows the control loop: samples wait in Zenoh ring buffers (a full ring drops its oldest)
drained `drain_hz` times a second, the gateway does not watch its liveliness (its death stops
nothing), and the server sends from its own threads.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from pathlib import Path

import foxglove
from foxglove.messages import FrameTransforms, JointStates, Log, SceneUpdate

from safewbc.runtime.stack import StackConfig
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import WireError
from safewbc.safety.state_checks import SafetyChecker
from safewbc.viz.foxglove_frames import RobotFrames, log_entry, overlay_of
from schemas import TOPICS, RunMode
from schemas.topics import key

log = logging.getLogger("safewbc.dashboard")

RELAYED = ("safety/status", "safety/estop", "gateway/status", "events", "config", "log")
VIZ = {
    "viz/transforms": FrameTransforms,
    "viz/joints": JointStates,
    "viz/safety": SceneUpdate,
    "viz/scene": SceneUpdate,
    "viz/log": Log,
}


class _Listener(foxglove.ServerListener):
    """Marks the scene for re-sending when a client subscribes to it (the loop sends it)."""

    def __init__(self, scene_topic: str):
        self.scene_topic, self.resend = scene_topic, threading.Event()

    def on_subscribe(self, client, channel) -> None:
        if channel.topic == self.scene_topic:
            self.resend.set()


class DashboardService:
    def __init__(self, node: Node, stack: StackConfig, stop: threading.Event):
        self.node, self.stack, self.stop = node, stack, stop
        self.cfg = cfg = stack.dashboard
        self.checker = SafetyChecker(stack)
        self.frames = RobotFrames(self.checker.model)
        self.scene = self.frames.scene(stack.robot)
        self.ctx = foxglove.Context()
        self.listener = _Listener(key(stack.robot, "viz/scene"))
        self.lockstep = stack.mode == RunMode.LOCKSTEP
        self.t, self.t0_ns = 0.0, time.time_ns()
        control_hz = float(stack.run_config().control_hz)
        rates = {
            "viz/transforms": f"{cfg.viz_hz:g} Hz of robot time",
            "viz/joints": f"{cfg.viz_hz:g} Hz of robot time",
            "viz/safety": f"{cfg.viz_hz:g} Hz of robot time",
            "viz/scene": "once per subscription",
            "viz/log": "per log record",
            "diagnostics": f"{min(cfg.plot_hz, control_hz):g} Hz of robot time",
        } | {name: TOPICS[name].rate for name in RELAYED}
        self.channels: dict[str, foxglove.Channel] = {}
        for name, cls in VIZ.items():
            s = cls.get_schema()
            self._channel(name, foxglove.Schema(name=s.name, encoding=s.encoding, data=bytes(s.data)), rates)
        for name in (*RELAYED, "diagnostics"):
            model = TOPICS[name].model
            schema = json.dumps(model.model_json_schema()).encode()
            self._channel(
                name, foxglove.Schema(name=model.__name__, encoding="jsonschema", data=schema), rates
            )
        capacity = max(256, 4 * math.ceil(control_hz / cfg.drain_hz))  # a few drains of 500 Hz
        self.inboxes = {
            name: node.inbox(key(stack.robot, name), capacity) for name in ("state", "diagnostics", *RELAYED)
        }
        self.next_viz_t = self.next_plot_t = 0.0
        self.sent: dict[str, int] = {}
        tls = {}
        if cfg.tls_cert is not None:
            try:
                tls = {"tls_cert": Path(cfg.tls_cert).read_bytes(), "tls_key": Path(cfg.tls_key).read_bytes()}
            except OSError as e:
                raise RuntimeError(f"dashboard TLS: cannot read {e.filename}: {e.strerror}") from e
        url = f"{'wss' if tls else 'ws'}://{cfg.host}:{cfg.port}"
        try:
            self.server = foxglove.start_server(
                name=f"safewbc {stack.robot}",
                host=cfg.host,
                port=cfg.port,
                capabilities=[foxglove.Capability.Time] if self.lockstep else [],
                server_listener=self.listener,
                context=self.ctx,
                **tls,
            )
        except Exception as e:  # a port in use, an address not on this host, a bad certificate
            raise RuntimeError(f"cannot serve {url}: {e}") from e
        log.info("serving %s (Foxglove: open connection, Foxglove WebSocket)", url)
        node.stop_when_run_ends(stop)
        node.announce()

    def _channel(self, name: str, schema: foxglove.Schema, rates: dict[str, str]) -> None:
        encoding = "json" if schema.encoding == "jsonschema" else schema.encoding
        self.channels[name] = foxglove.Channel(
            key(self.stack.robot, name),
            schema=schema,
            message_encoding=encoding,
            context=self.ctx,
            metadata={"rate": rates[name]},
        )

    def _log_time(self) -> int:
        return self.t0_ns + int(round(self.t * 1e9)) if self.lockstep else time.time_ns()

    def _send(self, name: str, data: bytes) -> None:
        self.channels[name].log(data, log_time=self._log_time())
        self.sent[name] = self.sent.get(name, 0) + 1

    def _valid(self, topic: str, raw: bytes):
        msg, reason, detail = self.node.check(topic, TOPICS[topic].model, raw, check_order=True)
        if msg is not None and topic == "state":
            try:
                self.checker.check_state(msg)
            except WireError as e:
                msg, reason, detail = None, e.reason, e.detail
        if msg is None:
            self.node.drop(topic, reason, detail)
        return msg

    def _on_state(self, msg) -> None:
        self.t = max(self.t, msg.header.t)
        if self.t < self.next_viz_t:
            return
        self.next_viz_t = self.t + 1.0 / self.cfg.viz_hz - 1e-9
        self.checker.on_state(msg)
        d = self.checker.data
        self._send("viz/transforms", self.frames.transforms(d, self.t).encode())
        self._send("viz/joints", self.frames.joint_states(d, self.t).encode())
        self._send("viz/safety", overlay_of(self.checker, self.stack.robot, self.t).encode())

    def drain(self) -> None:
        """What waits now, in topic order: the states (the robot's time first), then the rest."""
        for _key, raw in self.inboxes["state"].drain():
            msg = self._valid("state", raw)
            if msg is not None:
                self._on_state(msg)
        for _key, raw in self.inboxes["diagnostics"].drain():
            msg = self._valid("diagnostics", raw)
            if msg is not None and msg.header.t >= self.next_plot_t:
                self.next_plot_t = msg.header.t + 1.0 / self.cfg.plot_hz - 1e-9
                self._send("diagnostics", raw)
        for name in RELAYED:
            for _key, raw in self.inboxes[name].drain():
                msg = self._valid(name, raw)
                if msg is None:
                    continue
                self._send(name, raw)
                if name == "log":
                    self._send("viz/log", log_entry(msg).encode())
        if self.listener.resend.is_set():
            self.listener.resend.clear()
            self._send("viz/scene", self.scene.encode())
        if self.lockstep:
            self.server.broadcast_time(self._log_time())

    def run(self) -> int:
        period = 1.0 / self.cfg.drain_hz
        try:
            while not self.stop.is_set():
                t0 = time.monotonic()
                self.drain()
                self.stop.wait(max(0.0, period - (time.monotonic() - t0)))
            self.drain()
        finally:
            self.node.stats.update({f"sent_{k.replace('/', '_')}": v for k, v in self.sent.items()})
            self.server.stop()
        return 0


def build(node: Node, stack: StackConfig, stop: threading.Event, _args) -> DashboardService:
    return DashboardService(node, stack, stop)
