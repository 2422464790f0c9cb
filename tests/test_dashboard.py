"""The live dashboard: a Foxglove WebSocket client connected during a lockstep run receives the
3D view, the barrier values and the gateway's mode at the rates the channels advertise."""

import json
import threading

import pytest

from safewbc.experiments import make_config
from safewbc.runtime.launch import Launch, free_ports
from safewbc.runtime.stack import DashboardConfig, StackConfig

pytest.importorskip("websockets")
from safewbc.viz.ws_client import FoxgloveClient  # noqa: E402


def _rate(stamps: list[int]) -> float:
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)


def test_a_websocket_client_receives_the_run_live_at_the_advertised_rates(tmp_path):
    (port,) = free_ports(1)
    stack = StackConfig.for_run(make_config("arms", duration=4.0), "lockstep")
    stack.dashboard = DashboardConfig(enabled=True, port=port)
    client = FoxgloveClient(port, deadline_s=150.0)
    thread = threading.Thread(target=client.run, daemon=True)
    thread.start()
    launch = Launch(stack, tmp_path, progress=False, wall_timeout_s=120.0)
    rc = launch.run()
    thread.join(20.0)
    assert not thread.is_alive() and client.error is None, client.error
    assert rc == 0 and all(p.poll() is not None for p in launch.procs.values())
    assert client.server_info["capabilities"] == ["time"]  # no client publishing: it cannot command
    meta = {c["topic"]: c for c in client.channels.values()}
    g = "safewbc/g1/"
    assert meta[g + "viz/transforms"]["schemaName"] == "foxglove.FrameTransforms"
    assert meta[g + "viz/transforms"]["metadata"]["rate"] == "30 Hz of robot time"
    got = client.received
    # the 3D view at 30 Hz of robot time (the log time is robot time in lockstep)
    tfs = [s for s, _ in got[g + "viz/transforms"]]
    assert len(tfs) >= 60 and _rate(tfs) == pytest.approx(30.0, rel=0.05)
    assert len(got[g + "viz/safety"]) == len(tfs) and len(got[g + "viz/scene"]) >= 1
    # barrier values as the monitor measures them, and the gateway's mode (10 Hz of robot time)
    statuses = [json.loads(raw) for _, raw in got[g + "safety/status"]]
    assert len(statuses) >= 20 and all(s["ok"] for s in statuses)
    barriers = [s["barriers"] for s in statuses if s["barriers"]]
    assert len(barriers) >= 20 and all(b["left_fist_height"] > -0.002 for b in barriers)  # enforced
    assert min(b["right_fist_height"] for b in barriers) < -0.01  # observed only: it crosses
    gateway = [(s, json.loads(raw)) for s, raw in got[g + "gateway/status"]]
    assert {m["mode"] for _, m in gateway} >= {"torque"}
    robot_time = [m["header"]["t"] for _, m in gateway if m["mode"] == "torque"]
    assert len(robot_time) >= 20 and _rate([int(t * 1e9) for t in robot_time]) == pytest.approx(10.0, rel=0.1)
    diag = [s for s, _ in got[g + "diagnostics"]]
    assert _rate(diag) == pytest.approx(50.0, rel=0.05)
    assert any(json.loads(raw)["service"] == "sim" for _, raw in got[g + "log"])


def test_a_port_in_use_stops_the_launch_before_the_run_and_says_why(tmp_path, capsys):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        stack = StackConfig.for_run(make_config("squat", duration=1.0), "lockstep")
        stack.dashboard = DashboardConfig(enabled=True, port=busy.getsockname()[1])
        launch = Launch(stack, tmp_path, progress=False, wall_timeout_s=60.0)
        assert launch.run() != 0
    assert all(p.poll() is not None for p in launch.procs.values()) and "sim" not in launch.procs
    err = capsys.readouterr().err
    assert "the dashboard did not come up" in err and "Address already in use" in err, err


def test_with_a_certificate_it_serves_wss_only(tmp_path):
    """`dashboard.tls_cert`/`tls_key`: a viewer trusting the certificate's CA receives the run over
    wss://; a plain ws:// viewer gets nothing."""
    import ssl

    from safewbc.runtime.security import make_pki

    pki = make_pki(tmp_path / "pki", ("dashboard",))
    ident = pki.identities["dashboard"]
    (port,) = free_ports(1)
    stack = StackConfig.for_run(make_config("squat", duration=2.0), "lockstep")
    stack.dashboard = DashboardConfig(
        enabled=True, port=port, tls_cert=str(ident.cert), tls_key=str(ident.key)
    )
    context = ssl.create_default_context(cafile=str(pki.ca_cert))
    secure, plain = FoxgloveClient(port, 120.0, ssl_context=context), FoxgloveClient(port, 120.0)
    threads = [threading.Thread(target=c.run, daemon=True) for c in (secure, plain)]
    for th in threads:
        th.start()
    launch = Launch(stack, tmp_path / "run", progress=False, wall_timeout_s=100.0)
    assert launch.run() == 0
    for th in threads:
        th.join(20.0)
    assert secure.error is None, secure.error
    assert len(secure.received["safewbc/g1/viz/transforms"]) >= 30
    assert plain.error is not None or not plain.received  # refused: not a TLS handshake


def test_a_certificate_without_its_key_is_refused_naming_both():
    with pytest.raises(ValueError, match="tls_cert and tls_key go together"):
        DashboardConfig(tls_cert="cert.pem")
