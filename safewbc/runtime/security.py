"""An authenticated wire: a throwaway PKI, a Zenoh router with mTLS and per-key access control,
and client configurations for each identity (`safewbc launch`, unless `--insecure`; `safewbc pki`).

Layout (Zenoh's own mechanisms, `../shared`-verified behaviour in the docs): one router, the
single enforcement point; every service is a Zenoh *client* of it over `tls/` with its own
certificate (CN = its identity), so clients never talk to each other directly. The router's
`access_control` is default-deny, with allow-lists:

    put (ingress)  state, gateway/status          sim
                   references                     planner
                   command, diagnostics           wbc
                   safety/status, safety/estop,   safety_monitor
                   config
                   gateway/rearm, cmd_vel         operator
                   (events, log only)             dashboard
                   events, log                    every service
    liveliness     alive/<name>                   <name> only
    subscribe, liveliness subscribe/query, and delivery (egress) of everything: every identity

A session without a certificate from the run's CA cannot connect at all; an identity putting on a
key it does not own is dropped by the router (the publisher gets no signal: the receivers never
see it). Every put is also bounded in size (`low_pass_filter`, `MAX_MESSAGE_BYTES`) and shared
memory is off (it would bypass the bound). The identity a receiver can trust is the key: only
its owner can put there (`Header.source` is the sender's own claim).

Keys are written 0600 in a 0700 directory; the CA key is kept only for the run's lifetime.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
from dataclasses import dataclass
from pathlib import Path

from .transport import MAX_SAMPLE_BYTES

SERVICE_KEYS = {
    "sim": ("state", "gateway/status", "events", "log"),
    "planner": ("references", "events", "log"),
    "wbc": ("command", "diagnostics", "events", "log"),
    "safety_monitor": ("safety/status", "safety/estop", "config", "events", "log"),
    "dashboard": ("events", "log"),
    "operator": ("gateway/rearm", "cmd_vel"),
    "launcher": (),  # watches the run: subscribe only
}
MAX_MESSAGE_BYTES = MAX_SAMPLE_BYTES  # the same cap as every receiver's (transport.py)


@dataclass(frozen=True)
class Identity:
    name: str
    cert: Path
    key: Path


@dataclass(frozen=True)
class Pki:
    ca_cert: Path
    identities: dict[str, Identity]


def _private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _san(hosts) -> list:
    from cryptography import x509

    out = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def make_pki(directory: Path, names, days: int = 2, hosts=("localhost", "127.0.0.1")) -> Pki:
    """A CA and one certificate per identity (EC P-256; CN = name; SAN `hosts`, the names the
    listeners are dialled by; server and client use), valid for `days`; PEM files in `directory`
    (created 0700)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    os.chmod(directory, 0o700)
    now = datetime.datetime.now(datetime.timezone.utc)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)

    def pem_key(k) -> bytes:
        return k.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "safewbc run CA")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    ca_path = directory / "ca.pem"
    ca_path.write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    identities = {}
    for name in names:
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.SubjectAlternativeName(_san(hosts)), critical=False)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
            )
            .sign(ca_key, hashes.SHA256())
        )
        cert_path, key_path = directory / f"{name}.pem", directory / f"{name}.key"
        cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        _private(key_path, pem_key(key))
        identities[name] = Identity(name, cert_path, key_path)
    return Pki(ca_path, identities)


def _size_filter(robot: str) -> list[dict]:
    return [
        {
            "id": "max_size",
            "flows": ["ingress", "egress"],
            "messages": ["put", "delete", "query", "reply"],
            "key_exprs": [f"safewbc/{robot}/**"],
            "size_limit": MAX_MESSAGE_BYTES,
        }
    ]


def access_control(robot: str, names) -> dict:
    """The router's default-deny rules (module doc) for these identities."""
    base = f"safewbc/{robot}"
    rules = [
        {
            "id": "declare",
            "messages": [
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": [f"{base}/**"],
        },
        {
            "id": "deliver",
            "messages": ["put", "liveliness_token"],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": [f"{base}/**"],
        },
    ]
    policies = [{"id": "everyone", "rules": ["declare", "deliver"], "subjects": list(names)}]
    for name in names:
        keys = [f"{base}/{k}" for k in SERVICE_KEYS.get(name, ())]
        own = [f"put_{name}"] if keys else []
        if keys:
            rules.append(
                {"id": f"put_{name}", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                 "key_exprs": keys}
            )  # fmt: skip
        if name in SERVICE_KEYS and name not in ("operator", "launcher"):
            rules.append(
                {"id": f"alive_{name}", "messages": ["liveliness_token"], "flows": ["ingress"],
                 "permission": "allow", "key_exprs": [f"{base}/alive/{name}"]}
            )  # fmt: skip
            own.append(f"alive_{name}")
        if own:
            policies.append({"id": f"p_{name}", "rules": own, "subjects": [name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": [{"id": n, "cert_common_names": [n]} for n in names],
        "policies": policies,
    }


def router_config(pki: Pki, robot: str, port: int, host: str = "127.0.0.1") -> dict:
    router = pki.identities["router"]
    names = [n for n in pki.identities if n != "router"]
    return {
        "mode": "router",
        "listen": {"endpoints": [f"tls/{host}:{port}"]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": str(pki.ca_cert),
                    "listen_certificate": str(router.cert),
                    "listen_private_key": str(router.key),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                },
            },
            "shared_memory": {"enabled": False},
        },
        "access_control": access_control(robot, names),
        "low_pass_filter": _size_filter(robot),
    }


def client_config(pki: Pki, name: str, robot: str, port: int, host: str = "127.0.0.1") -> dict:
    ident = pki.identities[name]
    return {
        "mode": "client",
        "connect": {"endpoints": [f"tls/{host}:{port}"]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {
            "link": {
                "tls": {
                    "root_ca_certificate": str(pki.ca_cert),
                    "connect_certificate": str(ident.cert),
                    "connect_private_key": str(ident.key),
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                }
            },
            "shared_memory": {"enabled": False},
        },
        "low_pass_filter": _size_filter(robot),
    }


MESH_RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}


def peer_config(
    pki: Pki, name: str, robot: str, ports: dict[str, int], host: str = "127.0.0.1", listen: bool = True
) -> dict:
    """A peer of a secure local mesh: it listens on its own TLS port (if it has one in `ports` and
    `listen`; a session that joins later under a service's identity only connects),
    connects to every other one, and carries the access control itself (in a mesh every receiver
    must: there is no router to enforce it); gossip is off, so no peer learns routes around it."""
    ident = pki.identities[name]
    names = [n for n in pki.identities if n != "router"]
    tls = {
        "root_ca_certificate": str(pki.ca_cert),
        "connect_certificate": str(ident.cert),
        "connect_private_key": str(ident.key),
        "listen_certificate": str(ident.cert),
        "listen_private_key": str(ident.key),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }
    return {
        "mode": "peer",
        "listen": {"endpoints": [f"tls/{host}:{ports[name]}"] if listen and name in ports else []},
        "connect": {
            "endpoints": [f"tls/{host}:{p}" for n, p in ports.items() if n != name],
            # peers start one after the other: redial a peer that is not up yet every 0.1-0.5 s
            # (Zenoh's default backs off to 4 s, and the launcher, up first, then missed a short
            # run's services altogether)
            "retry": MESH_RETRY,
        },
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls}, "shared_memory": {"enabled": False}},
        "access_control": access_control(robot, names),
        "low_pass_filter": _size_filter(robot),
    }


def write_deployment(out: Path, robot: str, host: str, port: int = 7447, days: int = 365) -> list[Path]:
    """A router layout for several machines (`safewbc pki`): the CA, one certificate per identity
    (SAN: `host`, localhost, 127.0.0.1), `router.json5` (listening on every interface, TLS only,
    the access control) and one client config per identity dialling `tls/<host>:<port>`. Copy
    each identity's files to the machine that runs it; the CA key is not kept."""
    out = Path(out)
    pki = make_pki(out / "pki", ("router", *SERVICE_KEYS), days=days, hosts=(host, "localhost", "127.0.0.1"))
    router = router_config(pki, robot, port, host="0.0.0.0")
    paths = [write_config(out / "router.json5", router)]
    for name in SERVICE_KEYS:
        paths.append(write_config(out / f"{name}.json5", client_config(pki, name, robot, port, host=host)))
    return paths


def write_config(path: Path, cfg: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(cfg, indent=2))
    return path
