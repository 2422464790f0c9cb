"""A minimal Foxglove WebSocket protocol client (`foxglove.sdk.v1`): what a viewer does, for the
tests and the loop benchmark (the dashboard's cost with a viewer connected). Needs `websockets`
(the test extra).

    client = FoxgloveClient(8765, deadline_s=60); threading.Thread(target=client.run).start()
    ... client.received["safewbc/g1/viz/transforms"]  # [(log time ns, payload bytes)]
"""

from __future__ import annotations

import asyncio
import json
import struct
import time

import websockets


class FoxgloveClient:
    """A minimal Foxglove WebSocket protocol client: subscribe to everything, keep each message's
    channel, timestamp and payload until the server goes away (or `deadline_s`); with
    `ssl_context`, over wss://."""

    def __init__(self, port: int, deadline_s: float, ssl_context=None):
        self.port, self.deadline = port, time.monotonic() + deadline_s
        self.ssl = ssl_context  # an ssl.SSLContext: connect with wss://
        self.channels: dict[int, dict] = {}
        self.server_info: dict | None = None
        self.received: dict[str, list[tuple[int, bytes]]] = {}
        self.error: Exception | None = None

    async def _session(self):
        while True:  # the server comes up with the dashboard service
            try:
                scheme = "wss" if self.ssl else "ws"
                ws = await websockets.connect(
                    f"{scheme}://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"], ssl=self.ssl
                )
                break
            except OSError:
                if time.monotonic() > self.deadline:
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            while time.monotonic() < self.deadline:
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.5)
                except asyncio.TimeoutError:
                    continue
                except websockets.exceptions.ConnectionClosed:
                    return
                if isinstance(m, str):
                    d = json.loads(m)
                    if d["op"] == "serverInfo":
                        self.server_info = d
                    elif d["op"] == "advertise":
                        new = {c["id"]: c for c in d["channels"]}
                        self.channels.update(new)
                        subs = [{"id": cid, "channelId": cid} for cid in new]
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif m[0] == 1:  # message data: subscription id, log time (ns), payload
                    sid, stamp = struct.unpack_from("<IQ", m, 1)
                    self.received.setdefault(self.channels[sid]["topic"], []).append((stamp, m[13:]))

    def run(self):
        try:
            asyncio.run(self._session())
        except Exception as e:  # reported by the test
            self.error = e
