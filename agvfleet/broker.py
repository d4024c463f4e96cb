"""An MQTT broker process for a fleet on loopback: Eclipse Mosquitto, or amqtt without it.

:func:`write_broker_files` writes what the broker reads into one folder: its
configuration (loopback listeners only), the password file (made with
``mosquitto_passwd``, so no password is stored in clear), the access control list
(:func:`fleet.transport.mqtt.mosquitto_acl`) and, when TLS files are given, a TLS listener
that requires them. :func:`start_broker` starts it as a :class:`~agvfleet.launch.Launched`
process and waits until its port answers.

Where ``/usr/sbin/mosquitto`` is absent, amqtt (pure Python, a development dependency) is
started instead, on the same port: it serves plain TCP with anonymous logins only, so
passwords, the ACL and TLS are Mosquitto's alone (:attr:`BrokerFiles.secured` says which
one runs). A site runs Mosquitto (deploy/mosquitto/).

Example::

    files = write_broker_files(folder, port=free_port(), users={"dispatcher": "pw"},
                               acl=mosquitto_acl(roster))
    broker = start_broker(files, log_dir)
    ...
    broker.stop()
"""

from __future__ import annotations

import getpass
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from agvfleet.launch import Launched, LaunchError, popen_in_own_group

__all__ = ["MOSQUITTO", "BrokerFiles", "TlsListener", "broker_url", "mosquitto_available",
           "start_broker", "write_broker_files"]

MOSQUITTO = Path("/usr/sbin/mosquitto")
MOSQUITTO_PASSWD = Path("/usr/bin/mosquitto_passwd")
HOST = "127.0.0.1"
# Bound on a broker's port answering, s.
_READY_S = 30.0
_POLL_S = 0.05


@dataclass(frozen=True)
class TlsListener:
    """A TLS listener: its port and the PEM files of the CA, the server's certificate and
    key (the certificate must name 127.0.0.1)."""

    port: int
    ca: Path
    cert: Path
    key: Path


@dataclass(frozen=True)
class BrokerFiles:
    """The broker's folder and what runs there. ``secured``: passwords and the ACL are
    enforced (Mosquitto); False for the amqtt fallback."""

    folder: Path
    port: int
    secured: bool
    tls: TlsListener | None = None

    @property
    def config(self) -> Path:
        return self.folder / ("mosquitto.conf" if self.secured else "amqtt.yaml")


def mosquitto_available() -> bool:
    """Whether Mosquitto and its password tool are installed."""
    return MOSQUITTO.is_file() and MOSQUITTO_PASSWD.is_file()


def write_broker_files(folder: Path, *, port: int, users: Mapping[str, str] | None,
                       acl: str | None, tls: TlsListener | None = None,
                       prefer_mosquitto: bool = True) -> BrokerFiles:
    """Write a broker configuration into ``folder`` (see the module docstring). ``users``
    None (and ``acl`` None) is a broker with anonymous logins, as amqtt always is."""
    folder.mkdir(parents=True, exist_ok=True)
    if not (prefer_mosquitto and mosquitto_available()):
        (folder / "amqtt.yaml").write_text(
            "listeners:\n  default:\n    type: tcp\n"
            f"    bind: {HOST}:{port}\n"
            "auth:\n  allow-anonymous: true\n  plugins: ['auth_anonymous']\n"
            "topic-check:\n  enabled: false\n", "utf-8")
        return BrokerFiles(folder, port, secured=False)
    lines = ["# written by agvfleet: loopback listeners only",
             "persistence false", "log_dest stdout",
             "log_type error", "log_type warning", "log_type notice", "log_type information",
             "per_listener_settings false", "max_queued_messages 10000"]
    if getpass.getuser() == "root":
        lines.append("user root")        # stay the owner of the files written here
    if users is None:
        lines.append("allow_anonymous true")
    else:
        lines += ["allow_anonymous false", f"password_file {folder / 'passwords'}"]
        pw = folder / "passwords"
        pw.write_text("", "utf-8")
        pw.chmod(0o600)
        for user, password in users.items():
            subprocess.run([str(MOSQUITTO_PASSWD), "-b", str(pw), user, password], check=True,
                           capture_output=True, timeout=30)
    if acl is not None:
        (folder / "acl").write_text(acl, "utf-8")
        lines.append(f"acl_file {folder / 'acl'}")
    lines.append(f"listener {port} {HOST}")
    if tls is not None:
        lines += [f"listener {tls.port} {HOST}", f"cafile {tls.ca}", f"certfile {tls.cert}",
                  f"keyfile {tls.key}", "tls_version tlsv1.2"]
    (folder / "mosquitto.conf").write_text("\n".join(lines) + "\n", "utf-8")
    return BrokerFiles(folder, port, secured=True, tls=tls)


def broker_url(files: BrokerFiles, user: str | None = None, password: str | None = None) -> str:
    """The ``mqtt://`` URL of the plain listener, with a login if given."""
    login = f"{user}:{password}@" if user and password is not None else (
        f"{user}@" if user else "")
    return f"mqtt://{login}{HOST}:{files.port}"


def start_broker(files: BrokerFiles, log_path: Path, *,
                 timeout_s: float = _READY_S) -> Launched:
    """Start the broker of ``files`` and wait until its port answers; LaunchError if it
    exits or does not answer within ``timeout_s``."""
    if files.secured:
        argv = [str(MOSQUITTO), "-c", str(files.config)]
    else:
        amqtt = Path(sys.executable).with_name("amqtt")
        argv = [str(amqtt) if amqtt.is_file() else shutil.which("amqtt") or "amqtt",
                "-c", str(files.config)]
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log_file = log_path.open("ab")
    try:
        popen = popen_in_own_group(argv, log_file)
    except OSError as exc:
        log_file.close()
        raise LaunchError(f"cannot start the MQTT broker {argv[0]}: {exc}") from None
    launched = Launched("mqtt-broker", argv, log_path, popen, log_file)
    deadline = time.monotonic() + timeout_s
    while True:
        if not launched.running:
            raise LaunchError(f"the MQTT broker exited at start\n{launched.tail()}")
        try:
            with socket.create_connection((HOST, files.port), timeout=0.5):
                return launched
        except OSError:
            pass
        if time.monotonic() >= deadline:
            launched.stop()
            raise LaunchError(f"the MQTT broker did not answer on {HOST}:{files.port} within "
                              f"{timeout_s:g} s\n{launched.tail()}")
        time.sleep(_POLL_S)
