"""The transport's polled subscription (used by the realtime wbc, which spins instead of sleeping):
it validates every sample it hands over, drops and counts bad ones like a callback subscription,
and gives the newest good message. Two Zenoh sessions on a free loopback port."""

import time

from safewbc.runtime.launch import free_ports
from safewbc.runtime.transport import Node, zenoh_config


def _state_fields(tick):
    return dict(
        tick=tick, q=[0.0] * 36, v=[0.0] * 35, wrenches={}, other_contacts=0, leg_contacts=0, mode="torque"
    )


def _wait_for(poller, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if (msg := poller.newest()) is not None:
            return msg
        time.sleep(0.005)
    return None


def test_poller_validates_counts_and_returns_the_newest_good_message():
    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    rx = Node("rx", "g1", zenoh_config("peer", listen=[ep]))
    tx = Node("tx", "g1", zenoh_config("peer", connect=[ep]))
    try:
        poller = rx.poller("state", capacity=16)
        pub = tx.publisher("state")
        assert pub.wait_matched(10.0)
        assert poller.newest() is None  # nothing sent yet: no blocking, no message
        pub.put(0.1, **_state_fields(1))
        first = _wait_for(poller)
        assert first is not None and first.tick == 1
        # bad samples between good ones: all drained, counted by reason; only the newest good is returned
        tx.session.put("safewbc/g1/state", b"\x00 not json")
        pub.put(0.2, **_state_fields(2))
        tx.session.put("safewbc/g1/state", b'{"header": {"schema_version": 99}}')
        pub.put(0.3, **_state_fields(3))
        tx.session.put("safewbc/g1/state", b'{"header": {"schema_version": 1, "seq": 9}}')
        # Zenoh's receiving thread fills the ring buffer meanwhile; drain until the last (bad)
        # sample was seen, keeping the newest good message handed over
        newest, deadline = None, time.monotonic() + 10.0
        while rx.rejected.get("wrong_schema", 0) < 1 and time.monotonic() < deadline:
            newest = poller.newest() or newest
            time.sleep(0.01)
        newest = poller.newest() or newest
        assert newest is not None and newest.tick == 3
        assert poller.newest() is None, "a drained message came back"
        assert (
            rx.rejected["malformed"] == 1
            and rx.rejected["wrong_version"] == 1
            and rx.rejected["wrong_schema"] == 1
        ), dict(rx.rejected)
        # a sequence number not above the last one seen is dropped as out of order (as for callbacks)
        tx._seq["state"] = 1
        pub.put(0.4, **_state_fields(4))
        time.sleep(0.2)
        assert poller.newest() is None and rx.rejected["out_of_order"] == 1, dict(rx.rejected)
        tx._seq["state"] = 10
        pub.put(0.5, **_state_fields(5))
        got = _wait_for(poller)
        assert got is not None and got.tick == 5
    finally:
        tx.close()
        rx.close()


def test_log_records_never_block_their_sender_in_any_mode():
    """`log` (a service's log records, sent from inside its loop) is DROP under congestion even in
    lockstep, where everything else blocks; in realtime the periodic streams drop too."""
    import zenoh

    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    lockstep = Node("a", "g1", zenoh_config("peer", listen=[ep]))
    realtime = Node("b", "g1", zenoh_config("peer", connect=[ep]), drop_when_congested=True)
    try:
        cc = lambda node, topic: node.publisher(topic).pub.congestion_control  # noqa: E731
        assert cc(lockstep, "log") == cc(realtime, "log") == zenoh.CongestionControl.DROP
        assert cc(lockstep, "state") == cc(lockstep, "events") == zenoh.CongestionControl.BLOCK
        assert cc(realtime, "state") == zenoh.CongestionControl.DROP
        assert cc(realtime, "events") == zenoh.CongestionControl.BLOCK
    finally:
        lockstep.close()
        realtime.close()
