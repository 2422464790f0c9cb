"""A service's Python log on the wire: every record also goes out as a `log` message (LogRecord),
so the monitor writes it into the MCAP (`foxglove.Log` on `viz/log`) and the dashboard shows it.

The handler never blocks or fails its caller: the `log` topic is published with congestion
control DROP in every mode (`Topic.lossy`: a hung receiver must not stall a control loop that
logs), records beyond `rate_hz` (a token bucket holding
`burst`) are counted and not sent, and the next record that is sent says how many went missing
(`dropped_before`); a record logged while publishing one (a Zenoh error) is not re-published. The
service's log file keeps every record either way.
"""

from __future__ import annotations

import logging
import threading
import time

from schemas import LogLevel

LEVELS = (
    (logging.CRITICAL, LogLevel.FATAL),
    (logging.ERROR, LogLevel.ERROR),
    (logging.WARNING, LogLevel.WARNING),
    (logging.INFO, LogLevel.INFO),
)


def level_of(levelno: int) -> LogLevel:
    """The wire level of a Python level number (below INFO: DEBUG)."""
    return next((name for n, name in LEVELS if levelno >= n), LogLevel.DEBUG)


class WireLogHandler(logging.Handler):
    """`logging.Handler` that publishes each record through `pub` (a `Pub` of the `log` topic);
    `clock()` gives the robot time the record refers to (the service's newest)."""

    def __init__(self, service: str, pub, clock=lambda: 0.0, rate_hz: float = 50.0, burst: int = 200):
        super().__init__(level=logging.INFO)
        self.service, self.pub, self.clock = service, pub, clock
        self.rate_hz, self.burst = float(rate_hz), float(burst)
        self.tokens, self.last = float(burst), time.monotonic()
        self.sent = self.dropped = self.pending_dropped = 0
        self._lock = threading.Lock()
        self._inside = threading.local()

    def _take_token(self) -> bool:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate_hz)
        self.last = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(self._inside, "active", False):
            return  # logged by the publishing itself
        self._inside.active = True
        try:
            with self._lock:
                if not self._take_token():
                    self.dropped += 1
                    self.pending_dropped += 1
                    return
                message = record.getMessage()
                if record.exc_info:
                    message += "\n" + logging.Formatter().formatException(record.exc_info)
                self.pub.put(
                    self.clock(),
                    service=self.service,
                    level=level_of(record.levelno),
                    logger=record.name[:200],
                    message=message[-2000:],  # a traceback's end names the error
                    file=(record.pathname or "")[-200:],
                    line=max(0, record.lineno or 0),
                    dropped_before=self.pending_dropped,
                )
                self.sent += 1
                self.pending_dropped = 0
        except Exception:  # the log must never take the service down
            self.dropped += 1
        finally:
            self._inside.active = False
