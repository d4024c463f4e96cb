"""Open a zenoh session in a ``with`` block, and explain why it could not be opened.

    with open_session(make_config(), name="dispatcher") as session:
        ...

zenoh reports every failure to open a client session with the same text ("Unable to connect
to any of [...]"), whether no router listens there, the router refused our user name and
password, or the TLS handshake failed. :func:`diagnose_open_failure` tells these apart by
probing the endpoint itself (a TCP connection, then a TLS handshake with the configured
files) and raises the matching named error with a message that says what to check.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import ssl
from collections.abc import Iterator

import zenoh

from fleet.transport.config import config_endpoints, config_get
from fleet.transport.endpoints import Endpoint, parse_endpoint
from fleet.transport.entities import close
from fleet.transport.errors import (
    AuthenticationError,
    ConnectError,
    TlsHandshakeError,
    TransportError,
)

__all__ = ["diagnose_open_failure", "open_session"]

log = logging.getLogger(__name__)

# Bound of each diagnostic probe, s: the endpoints are local or on the site network.
_PROBE_TIMEOUT_S = 1.0


def _tcp_reachable(endpoint: Endpoint) -> bool:
    if endpoint.host is None or endpoint.port is None or endpoint.protocol == "udp":
        return False
    if endpoint.protocol == "quic":
        return False  # UDP: no connection to probe
    try:
        with socket.create_connection((endpoint.host, endpoint.port), _PROBE_TIMEOUT_S):
            return True
    except OSError:
        return False


def _tls_problem(endpoint: Endpoint, config: zenoh.Config) -> str | None:
    """Do the TLS handshake zenoh would do; the reason it fails, or None when it succeeds."""
    assert endpoint.host is not None and endpoint.port is not None
    context = ssl.create_default_context(ssl.Purpose.SERVER_AUTH)
    root_ca = config_get(config, "transport/link/tls/root_ca_certificate")
    certificate = config_get(config, "transport/link/tls/connect_certificate")
    private_key = config_get(config, "transport/link/tls/connect_private_key")
    verify_name = config_get(config, "transport/link/tls/verify_name_on_connect")
    try:
        if root_ca:
            context.load_verify_locations(cafile=root_ca)
        if certificate and private_key:
            context.load_cert_chain(certificate, private_key)
    except (OSError, ssl.SSLError) as exc:
        return f"cannot load the TLS files: {exc}"
    context.check_hostname = verify_name is not False
    try:
        with (
            socket.create_connection((endpoint.host, endpoint.port), _PROBE_TIMEOUT_S) as raw,
            context.wrap_socket(raw, server_hostname=endpoint.host),
        ):
            return None
    except ssl.SSLCertVerificationError as exc:
        return exc.verify_message or str(exc)
    except (OSError, ssl.SSLError) as exc:
        return str(exc)


def diagnose_open_failure(config: zenoh.Config, exc: Exception) -> TransportError:
    """The named error that explains why ``zenoh.open(config)`` raised ``exc``."""
    mode = config_get(config, "mode") or "peer"
    if mode == "router":
        listen = ", ".join(config_endpoints(config, "listen")) or "(no listen endpoint)"
        return ConnectError(f"the zenoh router could not start (listening on {listen}): {exc}")
    endpoints = [parse_endpoint(text) for text in config_endpoints(config, "connect")]
    names = ", ".join(e.text for e in endpoints) or "(no connect endpoint)"
    reachable = [e for e in endpoints if _tcp_reachable(e)]
    if not reachable:
        # zenoh's own text adds only its source location to this
        return ConnectError(f"no zenoh router answers at {names}: is `agvfleet router` "
                            "running there?")
    target = reachable[0]
    if target.protocol == "tls":
        problem = _tls_problem(target, config)
        if problem is not None:
            return TlsHandshakeError(
                f"the TLS handshake with the router at {target.text} failed: {problem}; check "
                "that the root CA (transport/link/tls/root_ca_certificate) signed the "
                f"router's certificate and that the certificate is valid for {target.host}"
            )
    user = config_get(config, "transport/auth/usrpwd/user")
    if user:
        return AuthenticationError(
            f"authentication failed: the router at {target.text} refused the session for user "
            f"{user!r}; check the user name and password (transport/auth/usrpwd)"
        )
    return ConnectError(
        f"the router at {target.text} is reachable but refused the session; it may require a "
        f"user and password (transport/auth/usrpwd) or a client certificate ({exc})"
    )


@contextlib.contextmanager
def open_session(config: zenoh.Config, *, name: str = "session") -> Iterator[zenoh.Session]:
    """Open a zenoh session for the ``with`` block and close it on every path.

    Raises :class:`ConnectError` (or its :class:`AuthenticationError`,
    :class:`TlsHandshakeError` kinds) with a message that says what to check.
    """
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        raise diagnose_open_failure(config, exc) from exc
    log.debug("%s: zenoh session %s open", name, session.zid())
    try:
        yield session
    finally:
        close(session)
        log.debug("%s: zenoh session closed", name)
