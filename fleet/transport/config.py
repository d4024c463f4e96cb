"""Zenoh configurations built from a few explicit parameters, or loaded from ``deploy/``.

    config = make_config()                                   # client of tcp/127.0.0.1:7447
    config = make_config(mode="router", listen=["tcp/127.0.0.1:7447"])
    config = load_config_file("deploy/agent.json5", connect=["tls/127.0.0.1:7447"])

Rules that hold for every configuration made here:

- multicast scouting is off: nodes find the router through explicit endpoints only, so a test
  or a development run never answers or joins another zenoh network on the LAN;
- endpoints are loopback unless ``allow_remote`` is given (:mod:`fleet.transport.endpoints`);
- the link lease is short (2 s, a keep-alive every 0.5 s) so that a hung process is noticed
  within about 3 s; the lease a node announces is the one its peers use to drop it;
- a client gives up opening after ``connect_timeout_s`` (the router must be there), but once
  connected it reconnects by itself when the router goes away and comes back.

A router given ``fleet_zids`` (the zenoh ids of the fleet's own processes, each set with
``zid``) forwards data toward every other session with congestion control DROP, whatever the
publisher asked for: the fleet publishes with BLOCK so that nothing of the lockstep or the job
pipeline is lost, and on a shared router a BLOCK message waits for the slowest subscriber's
queue, which stalls the publisher's link for everyone. Toward an outsider (a monitoring tool,
a frozen viewer) a message that finds the queue full is dropped after the router's bounded
wait instead (:func:`outsider_qos`).
"""

from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import zenoh

from fleet.transport.endpoints import check_endpoints
from fleet.transport.errors import TransportConfigError

__all__ = [
    "DEFAULT_CONNECT_TIMEOUT_S",
    "DEFAULT_ENDPOINT",
    "DEFAULT_KEEP_ALIVE",
    "DEFAULT_LEASE_S",
    "RECONNECT_RETRY",
    "Credentials",
    "Mode",
    "TlsFiles",
    "config_dict",
    "config_endpoints",
    "config_get",
    "load_config_file",
    "make_config",
    "new_zid",
    "outsider_qos",
    "write_config_file",
    "write_private_file",
]

Mode = Literal["peer", "client", "router"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
# Lease announced to the other side of every link, s. The other side closes the link (and so
# drops our liveliness tokens) when it hears nothing for this long; measured on loopback, a
# SIGSTOPped client is dropped 2.0 s after it stops with this lease.
DEFAULT_LEASE_S = 2.0
# Keep-alive messages per lease: 4 gives one every 0.5 s, so three can be lost before the
# lease runs out (zenoh's own default ratio).
DEFAULT_KEEP_ALIVE = 4
# How long a client's first connection may take before opening the session fails, s.
DEFAULT_CONNECT_TIMEOUT_S = 10.0
# Reconnection back-off after a lost router, ms: first retry after 0.1 s, then doubling to
# at most 1 s, so a restarted router is found again within about a second.
RECONNECT_RETRY: Mapping[str, float] = {
    "period_init_ms": 100,
    "period_max_ms": 1000,
    "period_increase_factor": 2,
}


# How long a router waits for room in a session's queue before it drops a DROP message, us
# (zenoh's default, set here so that it is known): a slow outsider holds up a fleet link at
# most this long per message. Measured on loopback beside a subscriber taking 20 ms a
# message, 3000 back-to-back puts reached a fleet subscriber 0.05 s later than alone, and
# 3.5 s later without the DROP toward the outsider.
DROP_WAIT_US = 1000

# A zenoh id as a configuration's ``id`` takes it: 1 to 32 lowercase hex digits, the first
# not 0 (zenoh refuses leading zeros).
_ZID = re.compile(r"^[1-9a-f][0-9a-f]{0,31}$")


def new_zid() -> str:
    """A random zenoh id (16 bytes, lowercase hex) to give one process (``zid``)."""
    while True:
        zid = secrets.token_hex(16)
        if zid[0] != "0":
            return zid


def _check_zid(zid: str) -> str:
    if not isinstance(zid, str) or not _ZID.match(zid):
        raise TransportConfigError(
            f"zenoh id {zid!r} must be 1 to 32 lowercase hex digits, the first not 0"
        )
    return zid


def outsider_qos(fleet_zids: Sequence[str]) -> dict[str, Any]:
    """A router's ``qos`` section: data toward any session but ``fleet_zids`` goes with
    congestion control DROP, toward the fleet's own sessions with BLOCK.

    zenoh's QoS overwrite matches a session by its id only, never by "not this id", so the
    first item turns every session to DROP and the second turns the fleet's back to BLOCK.
    Only puts and deletes are concerned: queries and replies keep what their sender chose.
    """
    zids = [_check_zid(z) for z in fleet_zids]
    if not zids:
        raise TransportConfigError("outsider_qos needs the zenoh ids of the fleet's processes")
    data = ["put", "delete"]
    return {"network": [
        {"id": "outsiders get data they can drop", "messages": data, "flows": ["egress"],
         "key_exprs": ["**"], "overwrite": {"congestion_control": "drop"}},
        {"id": "the fleet gets all its data", "zids": zids, "messages": data,
         "flows": ["egress"], "key_exprs": ["**"], "overwrite": {"congestion_control": "block"}},
    ]}


def write_private_file(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path``, readable and writable by its owner only (mode 0600) from
    the start: a password never sits in a file others can read."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        os.fchmod(out.fileno(), 0o600)  # an existing file keeps its mode through O_CREAT
        out.write(text)
    return path


def write_config_file(path: str | Path, document: Mapping[str, Any]) -> Path:
    """Write a configuration document (:func:`config_dict`) as a file a node loads with
    ``--config``; mode 0600, as it may hold a password (:func:`write_private_file`)."""
    return write_private_file(path, json.dumps(document, indent=2, sort_keys=True) + "\n")


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for TLS links.

    ``root_ca`` verifies the other side (the router's certificate for a client; the clients'
    certificates for a router that requires them). ``certificate``/``private_key`` are this
    node's own: mandatory for a router (its server certificate), optional for a client (give
    both for mutual TLS; the router then knows the client by the certificate's common name).
    """

    root_ca: Path
    certificate: Path | None = None
    private_key: Path | None = None
    # Router only: refuse clients that present no certificate signed by root_ca.
    require_client_certificate: bool = False

    def __post_init__(self) -> None:
        if (self.certificate is None) != (self.private_key is None):
            raise TransportConfigError(
                "TLS: give both a certificate and its private key, or neither"
            )
        for label, path in (
            ("root CA", self.root_ca),
            ("certificate", self.certificate),
            ("private key", self.private_key),
        ):
            if path is not None and not Path(path).is_file():
                raise TransportConfigError(f"TLS {label} {str(path)!r} is not a readable file")


@dataclass(frozen=True)
class Credentials:
    """A zenoh user name and password (``transport/auth/usrpwd``)."""

    user: str
    password: str = field(repr=False)

    def __post_init__(self) -> None:
        if not self.user or ":" in self.user or any(c.isspace() for c in self.user):
            raise TransportConfigError(
                f"user name {self.user!r} must be non-empty, without ':' or spaces"
            )
        if not self.password or "\n" in self.password:
            raise TransportConfigError(f"the password of user {self.user!r} must be one line")

    @classmethod
    def from_file(cls, user: str, path: str | Path) -> Credentials:
        """Read the password of ``user`` from the first line of ``path`` (kept out of argv)."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise TransportConfigError(f"password file {str(path)!r}: {exc.strerror}") from exc
        lines = text.splitlines()
        return cls(user, lines[0] if lines else "")


def _check_mode(mode: str) -> Mode:
    if mode not in get_args(Mode):
        raise TransportConfigError(f"zenoh mode {mode!r} is not one of peer, client, router")
    return mode  # type: ignore[return-value]


def _tls_dict(mode: Mode, tls: TlsFiles) -> dict[str, Any]:
    section: dict[str, Any] = {"root_ca_certificate": str(tls.root_ca)}
    if mode == "router" and tls.certificate is None:
        raise TransportConfigError("TLS: a router needs its own certificate and private key")
    if tls.certificate is not None and tls.private_key is not None:
        if mode in ("router", "peer"):
            section["listen_certificate"] = str(tls.certificate)
            section["listen_private_key"] = str(tls.private_key)
        # A router presents the same certificate when it connects to another router.
        section["connect_certificate"] = str(tls.certificate)
        section["connect_private_key"] = str(tls.private_key)
    section["enable_mtls"] = tls.require_client_certificate or (
        mode != "router" and tls.certificate is not None
    )
    return section


def config_dict(
    *,
    mode: Mode = "client",
    connect: Sequence[str] | None = None,
    listen: Sequence[str] | None = None,
    tls: TlsFiles | None = None,
    credentials: Credentials | None = None,
    users_file: str | Path | None = None,
    access_control: Mapping[str, Any] | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    keep_alive: int = DEFAULT_KEEP_ALIVE,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
    gossip: bool = False,
    allow_remote: bool = False,
    zid: str | None = None,
    fleet_zids: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The zenoh configuration document that :func:`make_config` loads (see its docstring)."""
    mode = _check_mode(mode)
    if connect is None:
        connect = [] if mode == "router" else [DEFAULT_ENDPOINT]
    if listen is None:
        listen = [DEFAULT_ENDPOINT] if mode == "router" else []
    if isinstance(connect, str) or isinstance(listen, str):
        raise TransportConfigError("connect and listen take a list of endpoints, not a string")
    connect = check_endpoints(connect, allow_remote=allow_remote, what="connect endpoints")
    listen = check_endpoints(listen, allow_remote=allow_remote, what="listen endpoints")
    if mode == "client" and not connect:
        raise TransportConfigError("a zenoh client needs at least one connect endpoint")
    if mode == "client" and listen:
        raise TransportConfigError("a zenoh client cannot listen; use mode 'peer' or 'router'")
    if mode == "router" and not listen:
        raise TransportConfigError("a zenoh router needs at least one listen endpoint")
    if not lease_s > 0 or not connect_timeout_s > 0:
        raise TransportConfigError("lease_s and connect_timeout_s must be positive seconds")
    if keep_alive < 1:
        raise TransportConfigError(f"keep_alive must be at least 1, not {keep_alive}")
    if fleet_zids is not None and mode != "router":
        raise TransportConfigError("fleet_zids is a router's setting")

    connect_section: dict[str, Any] = {"endpoints": list(connect), "retry": dict(RECONNECT_RETRY)}
    if mode != "router":
        # Fail the open (with a message we can explain) rather than wait forever for a router;
        # reconnection after a loss is not affected by these two keys.
        connect_section["timeout_ms"] = round(connect_timeout_s * 1000)
        connect_section["exit_on_failure"] = True
    document: dict[str, Any] = {
        "mode": mode,
        "connect": connect_section,
        # Always explicit: zenoh's defaults listen on every interface (tcp/[::]:7447).
        "listen": {"endpoints": list(listen)},
        "scouting": {
            "multicast": {"enabled": False},
            "gossip": {"enabled": gossip},
        },
        "transport": {
            "link": {"tx": {"lease": round(lease_s * 1000), "keep_alive": keep_alive}},
        },
    }
    if mode == "router":
        # The router stamps every sample it routes, so subscribers can order what they get.
        document["timestamping"] = {"enabled": True}
    if tls is not None:
        document["transport"]["link"]["tls"] = _tls_dict(mode, tls)
    usrpwd: dict[str, Any] = {}
    if credentials is not None:
        usrpwd.update(user=credentials.user, password=credentials.password)
    if users_file is not None:
        if not Path(users_file).is_file():
            raise TransportConfigError(f"users file {str(users_file)!r} is not a readable file")
        usrpwd["dictionary_file"] = str(users_file)
    if usrpwd:
        document["transport"]["auth"] = {"usrpwd": usrpwd}
    if access_control is not None:
        document["access_control"] = {"enabled": True, **dict(access_control)}
    if zid is not None:
        document["id"] = _check_zid(zid)
    if fleet_zids is not None:
        document["qos"] = outsider_qos(fleet_zids)
        document["transport"]["link"]["tx"]["queue"] = {
            "congestion_control": {"drop": {"wait_before_drop": DROP_WAIT_US}}}
    return document


def _to_zenoh(document: Mapping[str, Any], where: str) -> zenoh.Config:
    try:
        return zenoh.Config.from_json5(json.dumps(document))
    except zenoh.ZError as exc:
        raise TransportConfigError(f"{where}: zenoh refused the configuration: {exc}") from exc


def make_config(
    *,
    mode: Mode = "client",
    connect: Sequence[str] | None = None,
    listen: Sequence[str] | None = None,
    tls: TlsFiles | None = None,
    credentials: Credentials | None = None,
    users_file: str | Path | None = None,
    access_control: Mapping[str, Any] | None = None,
    lease_s: float = DEFAULT_LEASE_S,
    keep_alive: int = DEFAULT_KEEP_ALIVE,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
    gossip: bool = False,
    allow_remote: bool = False,
    zid: str | None = None,
    fleet_zids: Sequence[str] | None = None,
) -> zenoh.Config:
    """A zenoh configuration for one node.

    ``mode``: "client" (default; connects to a router), "peer" or "router".
    ``connect``: endpoints to connect to; default ``[DEFAULT_ENDPOINT]`` (none for a router).
    ``listen``: endpoints to listen on; default ``[DEFAULT_ENDPOINT]`` for a router, none else.
    ``tls``: PEM files for ``tls/`` endpoints. ``credentials``: this node's user and password.
    ``users_file``: a router's ``user:password`` dictionary (one pair a line).
    ``access_control``: the ``access_control`` section (rules, subjects, policies,
    default_permission; see :mod:`fleet.transport.acl`); "enabled" is set for you.
    ``lease_s``: link lease announced to the other side, s; ``keep_alive``: keep-alives a lease.
    ``connect_timeout_s``: how long opening may wait for the first connection, s.
    ``gossip``: gossip scouting (peers learning each other through the router); off by default.
    ``allow_remote``: accept endpoints that are not loopback.
    ``zid``: this node's zenoh id (lowercase hex, :func:`new_zid`); default a random one.
    ``fleet_zids``: a router's list of the fleet's own processes' ids; data toward any other
    session is sent with congestion control DROP (:func:`outsider_qos`).

    Raises :class:`TransportConfigError` for any bad parameter.
    """
    document = config_dict(
        mode=mode, connect=connect, listen=listen, tls=tls, credentials=credentials,
        users_file=users_file, access_control=access_control, lease_s=lease_s,
        keep_alive=keep_alive, connect_timeout_s=connect_timeout_s, gossip=gossip,
        allow_remote=allow_remote, zid=zid, fleet_zids=fleet_zids,
    )
    return _to_zenoh(document, f"{mode} configuration")


def config_get(config: zenoh.Config, key: str) -> Any:
    """The value at ``key`` (e.g. "connect/endpoints") of a zenoh configuration, parsed."""
    raw = config.get_json(key)
    # zenoh-python returns the value as JSON text.
    return json.loads(raw) if isinstance(raw, str) else raw


def config_endpoints(config: zenoh.Config, section: Literal["connect", "listen"]) -> list[str]:
    """The connect or listen endpoints that apply to the configuration's own mode."""
    mode = config_get(config, "mode") or "peer"  # zenoh's default mode
    value = config_get(config, f"{section}/endpoints")
    if isinstance(value, Mapping):  # a mode-dependent value: {router: [...], peer: [...]}
        value = value.get(mode, [])
    return [str(v) for v in value or []]


def load_config_file(
    path: str | Path,
    *,
    connect: Sequence[str] | None = None,
    listen: Sequence[str] | None = None,
    credentials: Credentials | None = None,
    overrides: Mapping[str, Any] | None = None,
    allow_remote: bool = False,
) -> zenoh.Config:
    """Load a zenoh json5 configuration file (``deploy/*.json5``) and apply overrides.

    ``connect``/``listen`` replace the file's endpoints when given; ``credentials`` replaces
    its user and password; ``overrides`` maps further keys to values, e.g.
    ``{"transport/link/tls/root_ca_certificate": "/tmp/ca.pem"}``. Multicast scouting is
    switched off whatever the file says, and the resulting endpoints must be loopback unless
    ``allow_remote``.
    Raises :class:`TransportConfigError` naming the file.
    """
    path = Path(path)
    if not path.is_file():
        raise TransportConfigError(f"zenoh configuration file {str(path)!r} does not exist")
    try:
        config = zenoh.Config.from_file(path)
        if connect is not None:
            config.insert_json5("connect/endpoints", json.dumps(list(connect)))
        if listen is not None:
            config.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if credentials is not None:
            config.insert_json5("transport/auth/usrpwd/user", json.dumps(credentials.user))
            config.insert_json5(
                "transport/auth/usrpwd/password", json.dumps(credentials.password)
            )
        for key, value in (overrides or {}).items():
            config.insert_json5(key, json.dumps(value))
        config.insert_json5("scouting/multicast/enabled", "false")
    except zenoh.ZError as exc:
        raise TransportConfigError(f"{path}: zenoh refused the configuration: {exc}") from exc
    check_endpoints(
        config_endpoints(config, "connect"), allow_remote=allow_remote,
        what=f"{path}: connect endpoints",
    )
    check_endpoints(
        config_endpoints(config, "listen"), allow_remote=allow_remote,
        what=f"{path}: listen endpoints",
    )
    return config
