"""The deploy/ configurations on loopback: TLS with a development CA, user/password
authentication with a clear error for a wrong password, and the site access control (an agent
publishes only its own topics, receives only its own orders; only the dispatcher publishes
orders; only operators use the job API), by user name and by certificate common name."""

from __future__ import annotations

import contextlib
import re
import subprocess
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pydantic
import pytest
import zenoh

from fleet.site import load_site
from fleet.transport import (
    AuthenticationError,
    ConnectError,
    Credentials,
    NoReplyError,
    SiteRoster,
    TlsFiles,
    TlsHandshakeError,
    config_get,
    load_config_file,
    make_config,
    open_session,
    publish_json,
    query_json,
    serve_json,
    site_access_control,
    subscribe_json,
    undeclare,
    wait_for_queryable,
    wait_for_router,
    wait_for_subscriber,
)
from tests.integration.procs import ROOT, ProcessPool, free_port

DEPLOY = ROOT / "deploy"
PROMPT_S = 5.0
# The roster the access control of deploy/router.json5 is written for.
SITE, MANUFACTURER = "printing-factory", "agvfleet"
EXAMPLE_ROSTER = SiteRoster(
    site=SITE, manufacturer=MANUFACTURER, agents=("agv01", "agv02"), identities="both"
)
PASSWORDS = {
    "agv01": "pw-agv01",
    "agv02": "pw-agv02",
    "dispatcher": "pw-dispatcher",
    "operator": "pw:with:colons",
    "viewer": "pw-viewer",
}
CLIENT_FILE = {
    "agv01": "agent.json5",
    "agv02": "agent.json5",
    "dispatcher": "dispatcher.json5",
    "operator": "operator.json5",
    "viewer": "operator.json5",
}


def topic(serial: str, sub: str) -> str:
    return f"uagv/v2/{MANUFACTURER}/{serial}/{sub}"


class Msg(pydantic.BaseModel):
    text: str


@pytest.fixture(scope="module")
def dev_ca(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Certificates made by deploy/tls/make-dev-ca.sh for the roster's names."""
    out = tmp_path_factory.mktemp("tls")
    subprocess.run(
        ["bash", str(DEPLOY / "tls" / "make-dev-ca.sh"), str(out), *PASSWORDS],
        check=True, capture_output=True, timeout=60,
    )
    return out


@pytest.fixture(scope="module")
def other_ca(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A second, unrelated development CA."""
    out = tmp_path_factory.mktemp("other-tls")
    subprocess.run(
        ["bash", str(DEPLOY / "tls" / "make-dev-ca.sh"), str(out), "agv01"],
        check=True, capture_output=True, timeout=60,
    )
    return out


@dataclass(frozen=True)
class Site:
    """A router started from deploy/router.json5, and how to open its clients' sessions."""

    endpoint: str
    ca: Path

    def config(self, name: str, password: str | None = None, **overrides: object) -> zenoh.Config:
        """deploy/<role>.json5 for ``name`` with this site's endpoint, CA and test password."""
        return load_config_file(
            DEPLOY / CLIENT_FILE[name],
            connect=[self.endpoint],
            credentials=Credentials(name, password or PASSWORDS[name]),
            overrides={
                "transport/link/tls/root_ca_certificate": str(self.ca / "ca.pem"),
                "connect/timeout_ms": 2000,
                **overrides,
            },
        )

    def session(self, name: str) -> contextlib.AbstractContextManager[zenoh.Session]:
        return open_session(self.config(name), name=name)


@pytest.fixture
def site(procs: ProcessPool, tmp_path: Path, dev_ca: Path) -> Site:
    """The router of deploy/router.json5 on a fresh loopback port, with test files."""
    users = tmp_path / "users.txt"
    users.write_text("".join(f"{user}:{pw}\n" for user, pw in PASSWORDS.items()))
    endpoint = f"tls/127.0.0.1:{free_port()}"
    config = load_config_file(
        DEPLOY / "router.json5",
        overrides={
            "transport/auth/usrpwd/dictionary_file": str(users),
            "transport/link/tls/root_ca_certificate": str(dev_ca / "ca.pem"),
            "transport/link/tls/listen_certificate": str(dev_ca / "router.pem"),
            "transport/link/tls/listen_private_key": str(dev_ca / "router-key.pem"),
        },
    )
    path = tmp_path / "router.json5"
    path.write_text(str(config))
    procs.start_router(endpoint, "--config", str(path))
    return Site(endpoint, dev_ca)


def test_deploy_files_load_and_the_router_acl_matches_the_generator() -> None:
    for path in sorted(DEPLOY.glob("*.json5")):
        load_config_file(path)
    router = load_config_file(DEPLOY / "router.json5")
    acl = config_get(router, "access_control")
    expected = site_access_control(EXAMPLE_ROSTER)
    # zenoh fills in the optional fields of each entry with null.
    assert [{k: v for k, v in s.items() if v is not None} for s in acl["subjects"]] == expected[
        "subjects"
    ]
    assert [{k: r[k] for k in expected["rules"][0]} for r in acl["rules"]] == expected["rules"]
    assert acl["policies"] == expected["policies"]
    assert acl["default_permission"] == "deny" and acl["enabled"] is True


def test_the_right_password_connects_over_tls(site: Site) -> None:
    with site.session("agv01") as session:
        wait_for_router(session, timeout_s=PROMPT_S)


def test_a_wrong_password_is_refused_and_the_error_says_so(site: Site) -> None:
    with pytest.raises(AuthenticationError) as caught, open_session(
        site.config("agv01", "not-the-password"), name="agent"
    ):
        pass
    message = str(caught.value)
    assert "authentication failed" in message
    assert "'agv01'" in message and "check the user name and password" in message
    assert site.endpoint in message


def test_no_credentials_are_refused(site: Site) -> None:
    config = site.config("agv01")
    config.insert_json5("transport/auth/usrpwd/user", "null")
    config.insert_json5("transport/auth/usrpwd/password", "null")
    with pytest.raises(ConnectError, match="may require a user and password"), open_session(
        config, name="anonymous"
    ):
        pass


def test_no_router_is_reported_as_such(dev_ca: Path) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    config = make_config(
        connect=[endpoint], tls=TlsFiles(dev_ca / "ca.pem"), connect_timeout_s=0.5
    )
    with (
        pytest.raises(ConnectError, match=re.escape(f"no zenoh router answers at {endpoint}")),
        open_session(config),
    ):
        pass


def test_a_wrong_ca_fails_the_tls_handshake(site: Site, other_ca: Path) -> None:
    config = site.config(
        "agv01", **{"transport/link/tls/root_ca_certificate": str(other_ca / "ca.pem")}
    )
    with (
        pytest.raises(TlsHandshakeError, match=r"TLS handshake .* failed: unable to get local"),
        open_session(config, name="agent"),
    ):
        pass


class Inbox:
    """Messages received on one subscriber, in order, with a way to wait for one."""

    def __init__(self) -> None:
        self.keys: list[str] = []
        self._changed = threading.Condition()

    def __call__(self, key: str, msg: Msg) -> None:
        with self._changed:
            self.keys.append(key)
            self._changed.notify_all()

    def wait_for(self, key: str) -> list[str]:
        with self._changed:
            assert self._changed.wait_for(lambda: key in self.keys, PROMPT_S), self.keys
            return list(self.keys)


def test_an_agent_publishes_only_its_own_topics(site: Site) -> None:
    inbox = Inbox()
    with (
        site.session("dispatcher") as dispatcher,
        site.session("agv01") as agent,
        subscribe_json(dispatcher, "uagv/v2/*/*/*", Msg, inbox, name="dispatcher"),
    ):
        wait_for_subscriber(agent, topic("agv01", "state"), timeout_s=PROMPT_S)
        # Sent first on the same link: had the router let them through, they would arrive
        # before the agent's own state.
        for key in (topic("agv02", "order"), topic("agv01", "order"), topic("agv02", "state"),
                    topic("agv01", "instantActions")):
            publish_json(agent, key, Msg(text="forged"))
        publish_json(agent, topic("agv01", "state"), Msg(text="mine"))
        assert inbox.wait_for(topic("agv01", "state")) == [topic("agv01", "state")]


def test_only_the_dispatcher_orders_and_each_agent_gets_only_its_own(site: Site) -> None:
    own, spy, other = Inbox(), Inbox(), Inbox()
    with (
        site.session("dispatcher") as dispatcher,
        site.session("agv01") as agv1,
        site.session("agv02") as agv2,
        subscribe_json(agv1, topic("agv01", "order"), Msg, own, name="agv01"),
        subscribe_json(agv1, topic("agv02", "order"), Msg, spy, name="agv01"),
        subscribe_json(agv2, topic("agv02", "order"), Msg, other, name="agv02"),
    ):
        wait_for_subscriber(dispatcher, topic("agv01", "order"), timeout_s=PROMPT_S)
        wait_for_subscriber(dispatcher, topic("agv02", "order"), timeout_s=PROMPT_S)
        publish_json(dispatcher, topic("agv02", "order"), Msg(text="for agv02"))
        publish_json(dispatcher, topic("agv01", "order"), Msg(text="for agv01"))
        assert other.wait_for(topic("agv02", "order")) == [topic("agv02", "order")]
        assert own.wait_for(topic("agv01", "order")) == [topic("agv01", "order")]
        # agv02's order went out before agv01's, on the same links: agv01 never got it.
        assert spy.keys == []


def test_only_operators_use_the_job_api(site: Site) -> None:
    submit = f"fleet/{SITE}/jobs/submit"

    def accept(key: str, msg: Msg | None, parameters: Mapping[str, str]) -> Msg:
        assert msg is not None
        return Msg(text=f"accepted {msg.text}")

    with (
        site.session("dispatcher") as dispatcher,
        serve_json(dispatcher, submit, Msg, accept, name="dispatcher"),
    ):
        with site.session("operator") as operator:
            wait_for_queryable(operator, submit, timeout_s=PROMPT_S)
            reply = query_json(operator, submit, Msg, request=Msg(text="job"), timeout_s=PROMPT_S)
            assert reply == Msg(text="accepted job")
        for name in ("agv01", "viewer"):
            with site.session(name) as other, pytest.raises(NoReplyError):
                query_json(other, submit, Msg, request=Msg(text="job"), timeout_s=1.0)


def test_agents_hold_only_their_own_connection_token(site: Site) -> None:
    seen = Inbox()
    with site.session("dispatcher") as dispatcher, site.session("agv01") as agent:
        dispatcher.liveliness().declare_subscriber(
            "uagv/v2/*/*/connection",
            lambda sample: seen(str(sample.key_expr), Msg(text="")),
            history=True,
        )
        forged = agent.liveliness().declare_token(topic("agv02", "connection"))
        mine = agent.liveliness().declare_token(topic("agv01", "connection"))
        assert seen.wait_for(topic("agv01", "connection")) == [topic("agv01", "connection")]
        undeclare(forged)
        undeclare(mine)


def test_mutual_tls_identifies_agents_by_certificate(
    procs: ProcessPool, dev_ca: Path, tmp_path: Path
) -> None:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    roster = SiteRoster(
        site=SITE, manufacturer=MANUFACTURER, agents=("agv01", "agv02"),
        identities="cert_common_names",
    )
    router = make_config(
        mode="router", listen=[endpoint],
        tls=TlsFiles(dev_ca / "ca.pem", dev_ca / "router.pem", dev_ca / "router-key.pem",
                     require_client_certificate=True),
        access_control=site_access_control(roster),
    )
    path = tmp_path / "router.json5"
    path.write_text(str(router))
    procs.start_router(endpoint, "--config", str(path))

    def client(name: str | None) -> zenoh.Config:
        files = (
            TlsFiles(dev_ca / "ca.pem", dev_ca / f"{name}.pem", dev_ca / f"{name}-key.pem")
            if name else TlsFiles(dev_ca / "ca.pem")
        )
        return make_config(connect=[endpoint], tls=files, connect_timeout_s=1.0)

    with pytest.raises(ConnectError), open_session(client(None)):
        pass
    inbox = Inbox()
    with (
        open_session(client("dispatcher")) as dispatcher,
        open_session(client("agv01")) as agent,
        subscribe_json(dispatcher, "uagv/v2/*/*/*", Msg, inbox, name="dispatcher"),
    ):
        wait_for_subscriber(agent, topic("agv01", "state"), timeout_s=PROMPT_S)
        publish_json(agent, topic("agv02", "order"), Msg(text="forged"))
        publish_json(agent, topic("agv01", "state"), Msg(text="mine"))
        assert inbox.wait_for(topic("agv01", "state")) == [topic("agv01", "state")]


def test_an_agent_shares_only_its_own_intent_and_sees_the_others(site: Site) -> None:
    """Traffic coordination under the access control: an intent agv01 forges for agv02
    reaches nobody, its own does, and it reads agv02's."""
    def intent(serial: str) -> str:
        return f"fleet/{SITE}/traffic/{serial}/intent"

    pattern = f"fleet/{SITE}/traffic/*/intent"
    at_agv1, at_agv2 = Inbox(), Inbox()
    with (
        site.session("agv01") as agv1,
        site.session("agv02") as agv2,
        subscribe_json(agv1, pattern, Msg, at_agv1, name="agv01"),
        subscribe_json(agv2, pattern, Msg, at_agv2, name="agv02"),
    ):
        # remote: each session's own subscriber matches its key at once
        wait_for_subscriber(agv1, intent("agv01"), timeout_s=PROMPT_S, remote=True)
        wait_for_subscriber(agv2, intent("agv02"), timeout_s=PROMPT_S, remote=True)
        # the forgery first, on the same link as the real one that follows
        publish_json(agv1, intent("agv02"), Msg(text="forged"))
        publish_json(agv1, intent("agv01"), Msg(text="mine"))
        assert at_agv2.wait_for(intent("agv01")) == [intent("agv01")]
        publish_json(agv2, intent("agv02"), Msg(text="agv02's own"))
        assert intent("agv02") in at_agv1.wait_for(intent("agv02"))


def test_an_agent_asks_only_for_its_own_leases(site: Site) -> None:
    lease = f"fleet/{SITE}/traffic/*/lease"

    def answer(key: str, msg: Msg | None, parameters: Mapping[str, str]) -> Msg:
        return Msg(text=f"lease for {key.split('/')[3]}")

    with (
        site.session("dispatcher") as dispatcher,
        serve_json(dispatcher, lease, Msg, answer, name="dispatcher"),
        site.session("agv01") as agent,
    ):
        own = f"fleet/{SITE}/traffic/agv01/lease"
        wait_for_queryable(agent, own, timeout_s=PROMPT_S)
        assert query_json(agent, own, Msg, request=Msg(text="q"),
                          timeout_s=PROMPT_S) == Msg(text="lease for agv01")
        with pytest.raises(NoReplyError):
            query_json(agent, f"fleet/{SITE}/traffic/agv02/lease", Msg, request=Msg(text="q"),
                       timeout_s=1.0)


def test_the_deploy_roster_names_agvs_of_the_bundled_site() -> None:
    serials = {agv.id for agv in load_site(SITE).agvs}
    assert set(EXAMPLE_ROSTER.agents) <= serials
    for path in (DEPLOY / "router.json5", DEPLOY / "agent.json5",
                 DEPLOY / "zenoh-users.example.txt"):
        text = path.read_text(encoding="utf-8")
        named = set(re.findall(r"\bagv-?\d+\b", text))
        assert named and named <= serials, (path.name, named - serials)
