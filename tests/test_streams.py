"""Sender stream continuity (`runtime/streams.py`): one forged sample far ahead in sequence or
robot time cannot blind a receiver to the genuine stream."""

from safewbc.runtime.streams import MAX_T_AHEAD_S, RESYNC_AFTER, StreamGuard


def _genuine(guard, start, n, t0=0.0, dt=0.002, topic="state"):
    return [guard.check(topic, "sim", start + i, t0 + (start + i) * dt, True) for i in range(n)]


def test_a_forged_sample_far_ahead_is_refused_and_the_genuine_stream_goes_on():
    guard = StreamGuard()
    assert _genuine(guard, 0, 10) == [None] * 10
    assert guard.check("state", "sim", 2**32 - 1, 0.02, True)[0] == "seq_jump"
    assert guard.check("state", "sim", 10, 1e6, True)[0] == "time_jump"  # a future-stamped state
    assert guard.check("state", "sim", 10, 0.001, True)[0] == "time_backwards"
    assert guard.check("state", "sim", 5, 0.03, True)[0] == "out_of_order"
    assert _genuine(guard, 10, 100) == [None] * 100  # nothing of the above became the baseline
    assert guard.resyncs == 0


def test_a_forged_baseline_is_overcome_by_the_genuine_stream():
    """The forged sample came first: the genuine stream is refused until RESYNC_AFTER consistent
    samples, then accepted again (counted), and the forged stream gets no second chance."""
    guard = StreamGuard()
    assert guard.check("state", "sim", 2**32 - 2, 1e6, True) is None  # first sample: the baseline
    results = _genuine(guard, 1, 2 * RESYNC_AFTER)
    assert all(r is not None and r[0] == "out_of_order" for r in results[: RESYNC_AFTER - 1])
    assert results[RESYNC_AFTER - 1 :] == [None] * (RESYNC_AFTER + 1)
    assert guard.resyncs == 1
    assert guard.check("state", "sim", 2**32 - 1, 1e6 + 1, True)[0] == "seq_jump"


def test_inconsistent_refused_samples_never_resync():
    """Refused samples that do not continue each other (a forger alternating far-off values)
    never re-baseline the stream."""
    guard = StreamGuard()
    _genuine(guard, 0, 5)
    for i in range(5 * RESYNC_AFTER):
        seq, t = (2**31 + i, 1e6) if i % 2 else (2**20 + 5000 + i, 5e5)
        assert guard.check("state", "sim", seq, t, True) is not None
    assert guard.resyncs == 0 and _genuine(guard, 5, 3) == [None] * 3


def test_time_is_checked_only_on_the_robot_clock_and_per_sender():
    guard = StreamGuard()
    assert guard.check("cmd_vel", "op", 1, 0.0, False) is None
    assert guard.check("cmd_vel", "op", 2, 0.0, False) is None  # an operator tool may send t = 0
    assert guard.check("state", "sim", 1, 5.0, True) is None
    assert guard.check("state", "other", 1, 0.0, True) is None  # another sender: its own stream
    assert guard.check("state", "sim", 2, 5.0 + MAX_T_AHEAD_S, True) is None  # at the bound
    assert guard.check("state", "sim", 0, 6.0, True) is None  # seq 0: the sender restarted
