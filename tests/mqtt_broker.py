"""A real MQTT broker process for tests, on a free loopback port, with a throwaway CA.

    broker = MqttBroker.start(tmp_path, users={"dispatcher": "pw"}, acl=text, tls=True)
    url = broker.url("dispatcher", "pw")      # mqtt://dispatcher:pw@127.0.0.1:PORT
    broker.restart()                          # same port, same files
    broker.stop()

Mosquitto where it is installed (passwords, ACL and TLS enforced); amqtt otherwise, which
serves anonymous plain TCP only: a test that needs what only Mosquitto does calls
:func:`require_mosquitto`, which skips it with the reason. The CA, the server's certificate
(naming 127.0.0.1) and key are made by ``openssl`` for each broker and thrown away with the
test's folder. ``AGVFLEET_TEST_BROKER=amqtt`` runs the tests on amqtt where Mosquitto is
installed too (to check the fallback).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

from agvfleet.broker import (
    BrokerFiles,
    TlsListener,
    broker_url,
    mosquitto_available,
    start_broker,
    write_broker_files,
)
from agvfleet.launch import Launched, free_port
from tests.integration.procs import ManagedProcess, ProcessPool

__all__ = ["MqttBroker", "make_test_ca", "require_mosquitto", "use_mosquitto"]


def use_mosquitto() -> bool:
    """Whether the tests' brokers are Mosquitto (else amqtt)."""
    return mosquitto_available() and os.environ.get("AGVFLEET_TEST_BROKER") != "amqtt"


def require_mosquitto(what: str) -> None:
    """Skip the calling test unless Mosquitto is installed (amqtt cannot do ``what``)."""
    if not use_mosquitto():
        pytest.skip(f"{what} needs Mosquitto (/usr/sbin/mosquitto): the amqtt broker that "
                    "stands in for it accepts anonymous plain TCP only")


def make_test_ca(folder: Path) -> TlsListener:
    """A CA and a server certificate for 127.0.0.1, made with openssl (EC P-256, 1 day)."""
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("TLS tests need the openssl program to make a throwaway CA")
    folder.mkdir(parents=True, exist_ok=True)
    ca_key, ca, key, csr, cert = (folder / n for n in ("ca.key", "ca.crt", "server.key",
                                                       "server.csr", "server.crt"))
    ext = folder / "san.ext"
    ext.write_text("subjectAltName=IP:127.0.0.1\n", "utf-8")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*args: str) -> None:
        subprocess.run([openssl, *args], check=True, capture_output=True, timeout=60)

    run("req", "-x509", *ec, "-keyout", str(ca_key), "-out", str(ca), "-days", "1",
        "-subj", "/CN=agvfleet test CA")
    run("req", *ec, "-keyout", str(key), "-out", str(csr), "-subj", "/CN=127.0.0.1")
    run("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key),
        "-CAcreateserial", "-out", str(cert), "-days", "1", "-extfile", str(ext))
    return TlsListener(port=free_port(), ca=ca, cert=cert, key=key)


@dataclass
class MqttBroker:
    """One broker process and its files (see the module docstring)."""

    files: BrokerFiles
    process: Launched

    pool: ProcessPool | None = None

    @classmethod
    def start(cls, folder: Path, *, users: Mapping[str, str] | None = None,
              acl: str | None = None, tls: bool = False,
              pool: ProcessPool | None = None) -> MqttBroker:
        """Start a broker; with ``pool`` it is one of the pool's processes (stopped after
        those started later, and its log in the pool's report)."""
        mosquitto = use_mosquitto()
        listener = make_test_ca(folder / "tls") if tls and mosquitto else None
        files = write_broker_files(folder / "broker", port=free_port(), users=users, acl=acl,
                                   tls=listener, prefer_mosquitto=mosquitto)
        broker = cls(files, start_broker(files, folder / "broker.log"), pool)
        broker._adopt(None)
        return broker

    def _adopt(self, old: Launched | None) -> None:
        if self.pool is None:
            return
        p = self.process
        managed = ManagedProcess(p.name, p.argv, p.log_path, p.popen, p.log_file)
        self.process = managed
        if old is not None and old in self.pool.processes:
            self.pool.processes[self.pool.processes.index(old)] = managed
        else:
            self.pool.processes.append(managed)

    @property
    def secured(self) -> bool:
        return self.files.secured

    def url(self, user: str | None = None, password: str | None = None) -> str:
        """The plain listener's URL (amqtt ignores the login)."""
        if not self.secured:
            return broker_url(self.files)
        return broker_url(self.files, user, password)

    def tls_url(self, user: str, password: str) -> str:
        assert self.files.tls is not None
        return (f"mqtts://{user}:{password}@127.0.0.1:{self.files.tls.port}"
                f"?ca={self.files.tls.ca}")

    def restart(self) -> None:
        """Stop the broker and start it again on the same port with the same files."""
        old = self.process
        old.stop()
        self.process = start_broker(self.files, old.log_path)
        self._adopt(old)

    def kill(self) -> None:
        self.process.stop(timeout_s=0.0)

    def stop(self) -> None:
        self.process.stop()
