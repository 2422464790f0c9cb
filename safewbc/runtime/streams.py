"""Continuity of each sender's stream: sequence numbers and robot time that one forged sample
cannot hijack.

A receiver tracks, per (topic, source), the last accepted sequence number and robot time. A
sample is accepted when
    last_seq < seq ≤ last_seq + MAX_SEQ_JUMP      (seq 0: the sender restarted; any last_seq)
    last_t ≤ t ≤ last_t + MAX_T_AHEAD_S           (topics on the robot clock only)
and refused otherwise ("out_of_order", "seq_jump", "time_backwards", "time_jump"). One sample far
ahead (seq 2³²−1, or t = 10⁶ s) is thus refused instead of becoming the new baseline that makes
every genuine sample look old. If a forged sample did become the baseline anyway (it came first),
the genuine stream recovers by itself: `RESYNC_AFTER` consecutive refused samples that agree with
each other (each one continuing the previous one by the same rules) re-baseline the stream, which
is counted and logged. The identity in `source` is the sender's own claim: who may publish on a
key is the transport's access control's job, not this check's.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_SEQ_JUMP = 1 << 20  # samples a receiver may have missed (a ring buffer overflowing, a hang)
MAX_T_AHEAD_S = 1.0  # robot time between two accepted samples of one sender
RESYNC_AFTER = 25  # consecutive consistent refused samples that re-baseline a stream


@dataclass
class _Stream:
    seq: int
    t: float
    run: int = 0  # consecutive refused samples that agree with each other
    run_seq: int = 0
    run_t: float = 0.0


def _refusal(last_seq: int, last_t: float, seq: int, t: float, robot_clock: bool) -> tuple[str, str] | None:
    if seq != 0 and seq <= last_seq:
        return "out_of_order", f"seq {seq} after {last_seq}"
    if seq > last_seq + MAX_SEQ_JUMP:
        return "seq_jump", f"seq {seq} jumps {seq - last_seq} ahead of {last_seq}"
    if robot_clock and t < last_t:
        return "time_backwards", f"t {t:.6g} s before {last_t:.6g} s"
    if robot_clock and t > last_t + MAX_T_AHEAD_S:
        return "time_jump", f"t {t:.6g} s jumps {t - last_t:.6g} s ahead of {last_t:.6g} s"
    return None


class StreamGuard:
    """Per-(topic, source) continuity check (module doc). Not thread-safe: the caller locks."""

    def __init__(self):
        self.streams: dict[tuple[str, str], _Stream] = {}
        self.resyncs = 0

    def check(self, topic: str, source: str, seq: int, t: float, robot_clock: bool) -> tuple[str, str] | None:
        """None when the sample is accepted (and becomes the stream's last), else (reason, detail)."""
        k = (topic, source)
        st = self.streams.get(k)
        if st is None:
            self.streams[k] = _Stream(seq, t)
            return None
        why = _refusal(st.seq, st.t, seq, t, robot_clock)
        if why is None:
            st.seq, st.t, st.run = seq, t, 0
            return None
        continues = st.run > 0 and _refusal(st.run_seq, st.run_t, seq, t, robot_clock) is None
        st.run = st.run + 1 if continues else 1
        st.run_seq, st.run_t = seq, t
        if st.run >= RESYNC_AFTER:
            self.streams[k] = _Stream(seq, t)
            self.resyncs += 1
            return None
        return why
