"""The wire log handler: levels, the rate cap with its count, and no recursion or failure into the caller."""

import logging

from safewbc.runtime.wire_log import WireLogHandler, level_of
from schemas import LogLevel


class FakePub:
    def __init__(self, fail=False, log_inside=None):
        self.sent, self.fail, self.log_inside = [], fail, log_inside

    def put(self, t, **fields):
        if self.log_inside is not None:
            self.log_inside.warning("logged while publishing")
        if self.fail:
            raise RuntimeError("session closed")
        self.sent.append((t, fields))


def _logger(handler, name):
    lg = logging.getLogger(name)
    lg.propagate = False
    lg.handlers = [handler]
    lg.setLevel(logging.DEBUG)
    return lg


def test_levels_map_to_the_wire_and_debug_is_not_sent():
    assert level_of(logging.CRITICAL) == LogLevel.FATAL and level_of(logging.WARNING) == LogLevel.WARNING
    pub = FakePub()
    lg = _logger(WireLogHandler("wbc", pub, clock=lambda: 1.25), "t.levels")
    lg.debug("not sent")
    lg.info("tick %d", 3)
    try:
        raise ValueError("boom")
    except ValueError:
        lg.exception("failed")
    (t, info), (_, err) = pub.sent
    assert t == 1.25 and info["message"] == "tick 3" and info["level"] == LogLevel.INFO
    assert err["level"] == LogLevel.ERROR and "ValueError: boom" in err["message"]
    assert info["file"].endswith("test_wire_log.py") and info["line"] > 0


def test_the_rate_cap_counts_what_it_did_not_send_and_says_so_in_the_next_record():
    pub = FakePub()
    handler = WireLogHandler("sim", pub, rate_hz=1e-6, burst=3)
    lg = _logger(handler, "t.cap")
    for i in range(10):
        lg.warning("storm %d", i)
    assert len(pub.sent) == 3 and handler.dropped == 7 and handler.sent == 3
    handler.tokens = 1.0  # the bucket refilled
    lg.warning("after")
    assert pub.sent[-1][1]["dropped_before"] == 7 and handler.pending_dropped == 0


def test_a_failing_or_logging_publisher_never_raises_nor_recurses():
    lg_name = "t.fail"
    pub = FakePub(fail=True)
    handler = WireLogHandler("planner", pub)
    lg = _logger(handler, lg_name)
    pub.log_inside = lg  # the publishing itself logs (a Zenoh warning): not re-published
    lg.error("first")
    assert handler.dropped == 1 and handler.sent == 0
    pub.fail = False
    lg.error("second")
    assert [f["message"] for _t, f in pub.sent] == ["second"]
