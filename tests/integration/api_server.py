"""A real ``agvfleet api`` server process for the API, console and benchmark tests.

    api = start_api(procs, endpoint, tmp_path)
    with api.client("operator") as http:
        http.post("/api/v1/jobs", json={...})

The token file holds one token per role (``admin``, ``operator``, ``viewer``); each
client sends one of them. Every wait is bounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import httpx

from tests.integration.fleet import READY_S, SITE, agvfleet
from tests.integration.procs import ManagedProcess, ProcessPool, free_port

__all__ = ["TOKENS", "ApiServer", "start_api"]

TOKENS = {
    "admin": "admin-token-000000000000000000",
    "operator": "operator-token-0000000000000000",
    "viewer": "viewer-token-00000000000000000",
}


@dataclass
class ApiServer:
    """The server's process, address and token file."""

    process: ManagedProcess
    base_url: str
    tokens_file: Path

    def client(self, role: str | None, *, timeout_s: float = 15.0) -> httpx.Client:
        """An HTTP client with ``role``'s token (None: no token)."""
        headers = {} if role is None else {"Authorization": f"Bearer {TOKENS[role]}"}
        return httpx.Client(base_url=self.base_url, headers=headers, timeout=timeout_s)


def write_tokens(path: Path) -> Path:
    """A token file with one token per role; the holder's name is the role's."""
    path.write_text("# the tests' tokens\n" + "".join(
        f"{role}:{role}:{token}\n" for role, token in TOKENS.items()))
    return path


def start_api(procs: ProcessPool, endpoint: str, tmp_path: Path, *extra: str,
              site: str = SITE) -> ApiServer:
    """``agvfleet api`` on a free loopback port, once it serves."""
    tokens = write_tokens(tmp_path / "api-tokens.txt")
    port = free_port()
    process = agvfleet(procs, "api", "api", site, "--tokens", str(tokens), "--port", str(port),
                       "--connect", endpoint, *extra, ready=r"ready: api",
                       ready_timeout_s=READY_S)
    return ApiServer(process, f"http://127.0.0.1:{port}", tokens)
