"""The container deployment files in deploy/ (no Docker engine needed: files are checked, not run).

compose.yaml must start the router and the four services the way `safewbc launch --router`
does (Zenoh clients of one router, one run.json, the MCAP on a volume); the Zenoh configs must be
accepted by the installed Zenoh and actually route between clients; the Dockerfile must install
this project on Python >= 3.11.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shlex
import socket
import threading
import tomllib
import types
from pathlib import Path

import pytest
import yaml
import zenoh

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy"
ZENOH_DIR = DEPLOY / "zenoh"
SERVICES = ("safety_monitor", "sim", "planner", "wbc")
STACK_IN_CONTAINER = "/config/run.json"
CLIENT_IN_CONTAINER = "/deploy/zenoh/client.json5"


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((DEPLOY / "compose.yaml").read_text())


def _command(svc: dict) -> list[str]:
    cmd = svc["command"]
    return shlex.split(cmd) if isinstance(cmd, str) else [str(c) for c in cmd]


def _option(cmd: list[str], name: str) -> str:
    assert cmd.count(name) == 1, f"{name} must appear exactly once in {cmd}"
    return cmd[cmd.index(name) + 1]


def _mounts(svc: dict) -> dict[str, str]:
    """container path -> source (host path relative to deploy/, or a named volume)."""
    out = {}
    for v in svc.get("volumes", []):
        if isinstance(v, str):
            parts = v.split(":")
            out[parts[1]] = parts[0]
        else:
            out[v["target"]] = v["source"]
    return out


def _cfg_value(cfg: zenoh.Config, key: str):
    return json.loads(cfg.get_json(key))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _router_listen(compose) -> str:
    return _option(_command(compose["services"]["router"]), "--listen")


# --- compose.yaml --------------------------------------------------------------------------------


def test_compose_names_exactly_the_five_services(compose):
    assert set(compose["services"]) == {"router", *SERVICES}


def test_every_service_is_built_from_deploy_dockerfile_with_repo_root_context(compose):
    images = set()
    for name, svc in compose["services"].items():
        build = svc.get("build")
        assert isinstance(build, dict), f"{name}: no build section"
        context = (DEPLOY / build["context"]).resolve()  # relative to the compose file's directory
        assert context == ROOT, f"{name}: build context {context} is not the repository root"
        dockerfile = (context / build.get("dockerfile", "Dockerfile")).resolve()
        assert dockerfile == DEPLOY / "Dockerfile" and dockerfile.is_file(), (
            f"{name}: dockerfile {dockerfile}"
        )
        images.add(svc.get("image"))
    assert len(images) == 1 and None not in images, f"one image for all services, got {images}"


def test_services_share_a_user_defined_bridge_network(compose):
    nets = compose.get("networks") or {}
    assert len(nets) == 1
    ((net_name, net),) = nets.items()
    assert (net or {}).get("driver", "bridge") == "bridge"
    for name, svc in compose["services"].items():
        assert "network_mode" not in svc, name
        assert net_name in svc.get("networks", []), f"{name} is not on the {net_name} network"


@pytest.mark.parametrize("name", SERVICES)
def test_service_command_runs_its_module_with_stack_and_client_config(compose, name):
    svc = compose["services"][name]
    cmd = _command(svc)
    assert cmd[:3] == ["python", "-m", f"services.{name}"], cmd
    assert _option(cmd, "--stack") == STACK_IN_CONTAINER
    assert _option(cmd, "--zenoh-config") == CLIENT_IN_CONTAINER
    assert importlib.util.find_spec(f"services.{name}") is not None
    assert importlib.util.find_spec(f"services.{name}.__main__") is not None, "python -m needs a __main__"
    deps = svc.get("depends_on", [])
    assert "router" in (deps if isinstance(deps, list) else list(deps)), f"{name} must depend on the router"


@pytest.mark.parametrize("name", SERVICES)
def test_service_entry_point_parses_the_compose_arguments(compose, name, monkeypatch):
    """The real argument parser of safewbc.runtime.service gets the stack and Zenoh config file."""
    import safewbc.runtime.service as service

    seen = {}

    class FakeNode:
        rejected: dict = {}

        def __init__(self, node_name, robot, cfg, **_options):
            seen["node"] = (node_name, robot, cfg)

        def publisher(self, _topic):
            return types.SimpleNamespace(put=lambda *a, **k: None)

        def close(self):
            seen["closed"] = True

    def fake_load_stack(path):
        seen["stack"] = path
        return types.SimpleNamespace(robot="g1", mode="lockstep", realtime_priority={})

    def fake_zenoh_config(mode, listen, connect, config_file):
        seen["zenoh"] = (mode, listen, connect, config_file)
        return "cfg"

    monkeypatch.setattr(service, "load_stack", fake_load_stack)
    monkeypatch.setattr(service, "zenoh_config", fake_zenoh_config)
    monkeypatch.setattr(service, "Node", FakeNode)
    monkeypatch.setattr(service.signal, "signal", lambda *a: None)
    cmd = _command(compose["services"][name])
    monkeypatch.setattr(service, "settle_heap", lambda: None)  # not this test process's heap
    rc = service.service_main(
        name, lambda node, stack, stop, args: types.SimpleNamespace(run=lambda: 0), argv=cmd[3:]
    )
    assert rc == 0
    assert seen["stack"] == STACK_IN_CONTAINER
    assert seen["zenoh"][3] == CLIENT_IN_CONTAINER and seen["zenoh"][1:3] == ([], [])
    assert seen["node"][0] == name and seen.get("closed")


def test_router_command_is_safewbc_router(compose, capsys):
    cmd = _command(compose["services"]["router"])
    assert cmd[:2] == ["safewbc", "router"], cmd
    assert re.fullmatch(r"tcp/0\.0\.0\.0:\d+", _router_listen(compose))
    from safewbc.cli import main

    with pytest.raises(SystemExit) as e:  # the subcommand and its option exist
        main(["router", "--help"])
    assert e.value.code == 0 and "--listen" in capsys.readouterr().out


def test_router_port_is_published_for_remote_machines(compose):
    port = _router_listen(compose).rsplit(":", 1)[1]
    published = [str(p) for p in compose["services"]["router"].get("ports", [])]
    assert any(p.split(":")[-1].split("/")[0] == port for p in published), published


def test_volumes_mount_zenoh_config_and_logs(compose):
    stack_dir = str(Path(STACK_IN_CONTAINER).parent)
    for name in SERVICES:
        m = _mounts(compose["services"][name])
        assert "/deploy/zenoh" in m and (DEPLOY / m["/deploy/zenoh"]).resolve() == ZENOH_DIR, f"{name}: {m}"
        assert stack_dir in m and (DEPLOY / m[stack_dir]).resolve() == DEPLOY / "config", f"{name}: {m}"
    vols = [v for v in compose["services"]["safety_monitor"]["volumes"] if isinstance(v, str)]
    assert any(v.startswith("./zenoh:/deploy/zenoh:ro") for v in vols), "zenoh configs mounted read-only"
    logs = _mounts(compose["services"]["safety_monitor"]).get("/logs")
    assert logs is not None and logs in (compose.get("volumes") or {}), (
        "the monitor writes /logs to a declared volume"
    )


def test_sim_is_never_restarted_automatically(compose):
    assert str(compose["services"]["sim"].get("restart")) == "no"


# --- Zenoh configs ---------------------------------------------------------------------------------


def test_realtime_services_may_use_their_fifo_priority(compose):
    """The services that ask for SCHED_FIFO in realtime get an RLIMIT_RTPRIO that allows it
    (the image runs as non-root)."""
    from safewbc.runtime.stack import StackConfig

    prio = StackConfig(scenario="squat", run={}).realtime_priority
    assert set(prio) == {"sim", "wbc"}
    for name, p in prio.items():
        rt = compose["services"][name]["ulimits"]["rtprio"]
        assert rt >= p, (name, rt, p)


def test_every_zenoh_config_loads_and_disables_multicast():
    files = sorted(ZENOH_DIR.glob("*.json5"))
    assert {f.name for f in files} >= {"router.json5", "client.json5", "client-remote.json5"}
    for f in files:
        cfg = zenoh.Config.from_file(str(f))
        assert _cfg_value(cfg, "scouting/multicast/enabled") is False, f.name


def test_every_referenced_zenoh_config_exists(compose):
    for name in SERVICES:
        path = _option(_command(compose["services"][name]), "--zenoh-config")
        assert path.startswith("/deploy/zenoh/")
        local = ZENOH_DIR / path.removeprefix("/deploy/zenoh/")
        assert local.is_file(), local
        zenoh.Config.from_file(str(local))


def test_router_config_matches_router_command(compose):
    cfg = zenoh.Config.from_file(str(ZENOH_DIR / "router.json5"))
    assert _cfg_value(cfg, "mode") == "router"
    assert _cfg_value(cfg, "listen/endpoints") == [_router_listen(compose)]


def test_client_config_connects_to_the_router_service(compose):
    cfg = zenoh.Config.from_file(str(ZENOH_DIR / "client.json5"))
    assert _cfg_value(cfg, "mode") == "client"
    port = _router_listen(compose).rsplit(":", 1)[1]
    assert _cfg_value(cfg, "connect/endpoints") == [f"tcp/router:{port}"]


def test_remote_client_config_is_a_client_of_another_host(compose):
    cfg = zenoh.Config.from_file(str(ZENOH_DIR / "client-remote.json5"))
    assert _cfg_value(cfg, "mode") == "client"
    eps = _cfg_value(cfg, "connect/endpoints")
    port = _router_listen(compose).rsplit(":", 1)[1]
    assert len(eps) == 1 and eps[0].startswith("tcp/") and eps[0].endswith(f":{port}")
    assert not eps[0].startswith("tcp/router:"), "the service name 'router' only resolves inside compose"


def test_client_config_routes_through_a_safewbc_router():
    """client.json5, pointed at a local router as `safewbc router` builds it, delivers a sample."""
    from safewbc.runtime.transport import zenoh_config

    ep = f"tcp/127.0.0.1:{_free_port()}"
    router = zenoh.open(zenoh_config("router", listen=[ep]))
    sessions = []
    try:
        for _ in range(2):
            cfg = zenoh.Config.from_file(str(ZENOH_DIR / "client.json5"))
            cfg.insert_json5("connect/endpoints", json.dumps([ep]))
            sessions.append(zenoh.open(cfg))
        got = threading.Event()
        sub = sessions[0].declare_subscriber("safewbc/test/deploy", lambda s: got.set())
        for _ in range(50):  # until the subscription has propagated through the router
            sessions[1].put("safewbc/test/deploy", b"x")
            if got.wait(0.1):
                break
        assert got.is_set(), "no sample crossed the router"
        sub.undeclare()
    finally:
        for s in sessions:
            s.close()
        router.close()


# --- Dockerfile ------------------------------------------------------------------------------------


def _dockerfile_instructions() -> list[tuple[str, str]]:
    text = (DEPLOY / "Dockerfile").read_text()
    text = re.sub(r"\\\n", " ", text)  # line continuations
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            op, _, rest = line.partition(" ")
            out.append((op.upper(), rest.strip()))
    return out


def test_dockerfile_uses_python_311_or_newer():
    froms = [rest for op, rest in _dockerfile_instructions() if op == "FROM"]
    assert froms, "no FROM"
    m = re.match(r"python:3\.(\d+)", froms[-1])
    assert m and int(m.group(1)) >= 11, froms[-1]


def test_dockerfile_installs_the_project_and_all_its_packages():
    ins = _dockerfile_instructions()
    copies = {}
    for op, rest in ins:
        if op == "COPY":
            *srcs, dest = rest.split()
            for s in srcs:
                copies[s.rstrip("/")] = dest
    assert "pyproject.toml" in copies, "pyproject.toml is not copied"
    assert copies.get("setup.py") == copies["pyproject.toml"], "setup.py (the extension) is not copied"
    project_dir = copies["pyproject.toml"].rstrip("/")
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    for pattern in pyproject["tool"]["setuptools"]["packages"]["find"]["include"]:
        pkg = pattern.rstrip("*")
        if (ROOT / pkg).is_dir():
            assert pkg in copies and copies[pkg].rstrip("/") == f"{project_dir}/{pkg}", (
                f"package {pkg} not copied next to pyproject.toml"
            )
    runs = " && ".join(rest for op, rest in ins if op == "RUN")
    m = re.search(r"pip install\s+(?:(?:-c|--constraint)\s+\S+\s+|-\S+\s+)*(\S+)", runs)
    target = m.group(1).strip("\"'") if m else ""
    extras = re.search(r"\[([^\]]*)\]$", target)
    assert target.split("[")[0].rstrip("/") in (project_dir, "."), (
        f"pip install does not install {project_dir}: {runs}"
    )
    # the image drives a G1 too (`--gateway unitree-g1`, `safewbc robot-sim`)
    assert extras and "unitree" in extras.group(1).split(","), f"the unitree extra is not installed: {runs}"
    assert "-e " not in runs and "--editable" not in runs
    # the same locked dependency set as the README's install (dev.py)
    assert copies.get("constraints.txt", "").rstrip("/") == project_dir, "constraints.txt is not copied"
    assert re.search(
        rf"pip install\s+(?:-c|--constraint)\s+{re.escape(project_dir)}/constraints\.txt", runs
    ), runs


def test_the_lock_pins_every_dependency_of_the_project():
    """constraints.txt (dev.py lock) pins each direct dependency of pyproject.toml to one version."""
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, sep, version = line.partition("==")
            assert sep and version, f"not an exact pin: {line!r}"
            pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    deps = pyproject["project"]["dependencies"] + pyproject["project"]["optional-dependencies"]["test"]
    for dep in deps:
        name = re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9_.-]+", dep).group(0)).lower()
        assert name in pins, f"{dep} is not locked in constraints.txt"


def test_dockerfile_runs_as_non_root_with_a_default_command():
    ins = _dockerfile_instructions()
    users = [rest for op, rest in ins if op == "USER"]
    assert users and users[-1].split(":")[0] not in ("root", "0")
    assert not [r for op, r in ins if op == "ENTRYPOINT"], (
        "compose commands are full commands (no ENTRYPOINT)"
    )
    assert [r for op, r in ins if op == "CMD"], "no default CMD"
    runs = " ".join(rest for op, rest in ins if op == "RUN")
    assert re.search(r"chown\s+\S+\s+/logs", runs), "the non-root user must be able to write /logs"


# --- run.json for the containers ----------------------------------------------------------------------


def test_stack_command_writes_a_run_json_for_the_containers(tmp_path, capsys):
    from safewbc.cli import main
    from safewbc.runtime.stack import load_stack

    out = tmp_path / "run.json"
    assert main(["stack", "squat", "--mode", "realtime", "--mcap", "/logs/run.mcap", "--out", str(out)]) == 0
    stack = load_stack(out)
    assert stack.mcap_path == "/logs/run.mcap"
    assert stack.mode == "realtime" and stack.scenario == "squat"
    assert Path(stack.mcap_path).parent.as_posix() in _mounts(
        yaml.safe_load((DEPLOY / "compose.yaml").read_text())["services"]["safety_monitor"]
    )


def test_readme_documents_the_commands():
    text = (DEPLOY / "README.md").read_text()
    assert "safewbc stack squat --mode realtime --mcap /logs/run.mcap --out deploy/config/run.json" in text
    assert "docker compose -f deploy/compose.yaml up" in text
    assert "safewbc report" in text and "client-remote.json5" in text and "7447/tcp" in text


def test_the_wbc_does_not_load_the_simulator():
    """The controller runs on the robot computer next to a hardware gateway: building it must not
    import MuJoCo (a smaller process also dies faster: the kernel closes its Zenoh sockets only
    after unmapping its memory, which is what the gateway's liveliness watch waits for)."""
    import subprocess
    import sys

    code = """
import sys, threading
import services.wbc.service as w
from safewbc.experiments import make_config
from safewbc.runtime.stack import StackConfig
class FakeNode:
    rejected = {}
    def __init__(self): self.stats = {}
    def publisher(self, topic): return None
    def subscribe(self, *a, **k): pass
    def stop_when_run_ends(self, stop): pass
    def announce(self): pass
for scenario in ("squat", "arms", "walk"):
    w.WbcService(FakeNode(), StackConfig.for_run(make_config(scenario)), threading.Event())
print("mujoco" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
