"""Zenoh configurations: what make_config puts in them, and every refusal."""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any

import pytest
import zenoh

from fleet.transport import (
    DEFAULT_ENDPOINT,
    Credentials,
    TlsFiles,
    TransportConfigError,
    config_dict,
    config_endpoints,
    config_get,
    load_config_file,
    make_config,
    new_zid,
    write_config_file,
    write_private_file,
)


def test_the_default_is_a_client_of_the_loopback_router() -> None:
    config = make_config()
    assert config_get(config, "mode") == "client"
    assert config_endpoints(config, "connect") == [DEFAULT_ENDPOINT]
    assert config_endpoints(config, "listen") == []
    assert config_get(config, "scouting/multicast/enabled") is False
    assert config_get(config, "scouting/gossip/enabled") is False
    assert config_get(config, "transport/link/tx/lease") == 2000
    assert config_get(config, "transport/link/tx/keep_alive") == 4
    assert config_get(config, "connect/exit_on_failure") is True
    assert config_get(config, "connect/retry")["period_init_ms"] == 100


def test_a_router_listens_on_loopback_and_stamps_samples() -> None:
    config = make_config(mode="router")
    assert config_endpoints(config, "listen") == [DEFAULT_ENDPOINT]
    assert config_endpoints(config, "connect") == []
    assert config_get(config, "timestamping/enabled") is True


def test_credentials_tls_and_access_control_land_where_zenoh_reads_them(tmp_path: Path) -> None:
    for name in ("ca.pem", "me.pem", "me-key.pem", "users.txt"):
        (tmp_path / name).write_text("x")
    tls = TlsFiles(tmp_path / "ca.pem", tmp_path / "me.pem", tmp_path / "me-key.pem")
    client = config_dict(
        connect=["tls/127.0.0.1:7447"], tls=tls, credentials=Credentials("agv-1", "secret")
    )
    assert client["transport"]["auth"]["usrpwd"] == {"user": "agv-1", "password": "secret"}
    assert client["transport"]["link"]["tls"] == {
        "root_ca_certificate": str(tmp_path / "ca.pem"),
        "connect_certificate": str(tmp_path / "me.pem"),
        "connect_private_key": str(tmp_path / "me-key.pem"),
        "enable_mtls": True,
    }
    router = config_dict(
        mode="router", tls=tls, users_file=tmp_path / "users.txt",
        access_control={"default_permission": "deny", "rules": [], "subjects": [],
                        "policies": []},
    )
    assert router["transport"]["link"]["tls"]["listen_certificate"] == str(tmp_path / "me.pem")
    assert router["transport"]["link"]["tls"]["enable_mtls"] is False
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(tmp_path / "users.txt")
    assert router["access_control"]["enabled"] is True
    make_config(mode="router", tls=tls, users_file=tmp_path / "users.txt")  # zenoh accepts it


def test_credentials_keep_the_password_out_of_repr() -> None:
    assert "secret" not in repr(Credentials("agv-1", "secret"))


def test_credentials_from_a_password_file(tmp_path: Path) -> None:
    (tmp_path / "pw").write_text("s3cr:et\n")
    assert Credentials.from_file("agv-1", tmp_path / "pw").password == "s3cr:et"
    with pytest.raises(TransportConfigError, match=r"password file .*missing"):
        Credentials.from_file("agv-1", tmp_path / "missing")
    (tmp_path / "empty").write_text("")
    with pytest.raises(TransportConfigError, match="must be one line"):
        Credentials.from_file("agv-1", tmp_path / "empty")


@pytest.mark.parametrize(
    ("kwargs", "why"),
    [
        ({"mode": "server"}, "zenoh mode 'server' is not one of peer, client, router"),
        ({"connect": "tcp/127.0.0.1:7447"}, "a list of endpoints, not a string"),
        ({"connect": []}, "a zenoh client needs at least one connect endpoint"),
        ({"listen": ["tcp/127.0.0.1:7448"]}, "a zenoh client cannot listen"),
        ({"mode": "router", "listen": []}, "a zenoh router needs at least one listen endpoint"),
        ({"connect": ["tcp/192.168.1.10:7447"]}, "connect endpoints: .* is not a loopback"),
        ({"mode": "router", "listen": ["tcp/0.0.0.0:7447"]}, "listen endpoints: .* not a loop"),
        ({"lease_s": 0}, "lease_s and connect_timeout_s must be positive"),
        ({"connect_timeout_s": -1}, "lease_s and connect_timeout_s must be positive"),
        ({"keep_alive": 0}, "keep_alive must be at least 1"),
        ({"users_file": "/nonexistent/users.txt"}, "users file .* is not a readable file"),
    ],
)
def test_bad_parameters_are_refused_with_a_reason(kwargs: dict[str, object], why: str) -> None:
    with pytest.raises(TransportConfigError, match=why):
        make_config(**kwargs)  # type: ignore[arg-type]


def test_allow_remote_accepts_a_site_address() -> None:
    config = make_config(connect=["tcp/192.168.1.10:7447"], allow_remote=True)
    assert config_endpoints(config, "connect") == ["tcp/192.168.1.10:7447"]


@pytest.mark.parametrize(
    ("user", "password", "why"),
    [
        ("", "pw", "user name '' must be non-empty"),
        ("a:b", "pw", "without ':' or spaces"),
        ("a b", "pw", "without ':' or spaces"),
        ("agv-1", "", "must be one line"),
        ("agv-1", "two\nlines", "must be one line"),
    ],
)
def test_bad_credentials_are_refused(user: str, password: str, why: str) -> None:
    with pytest.raises(TransportConfigError, match=why):
        Credentials(user, password)


def test_bad_tls_files_are_refused(tmp_path: Path) -> None:
    (tmp_path / "ca.pem").write_text("x")
    with pytest.raises(TransportConfigError, match="both a certificate and its private key"):
        TlsFiles(tmp_path / "ca.pem", certificate=tmp_path / "ca.pem")
    with pytest.raises(TransportConfigError, match=r"TLS root CA .*missing\.pem.* not a readable"):
        TlsFiles(tmp_path / "missing.pem")
    with pytest.raises(TransportConfigError, match="a router needs its own certificate"):
        make_config(mode="router", tls=TlsFiles(tmp_path / "ca.pem"))


def test_a_config_file_is_loaded_with_overrides(tmp_path: Path) -> None:
    path = tmp_path / "node.json5"
    path.write_text(
        '// a comment\n{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7000"] },\n'
        "  scouting: { multicast: { enabled: true } } }\n"
    )
    config = load_config_file(path)
    assert config_endpoints(config, "connect") == ["tcp/127.0.0.1:7000"]
    # Multicast scouting is off whatever the file says.
    assert config_get(config, "scouting/multicast/enabled") is False
    config = load_config_file(
        path, connect=["tcp/127.0.0.1:7001"], credentials=Credentials("op", "pw"),
        overrides={"transport/link/tx/lease": 5000},
    )
    assert config_endpoints(config, "connect") == ["tcp/127.0.0.1:7001"]
    assert config_get(config, "transport/auth/usrpwd/user") == "op"
    assert config_get(config, "transport/link/tx/lease") == 5000
    assert isinstance(config, zenoh.Config)


def test_a_router_file_without_listen_endpoints_would_listen_everywhere(tmp_path: Path) -> None:
    path = tmp_path / "router.json5"
    path.write_text('{ mode: "router" }')  # zenoh's default: tcp/[::]:7447
    with pytest.raises(TransportConfigError, match="listen endpoints: 'tcp/\\[::\\]:7447' is not"):
        load_config_file(path)
    assert config_endpoints(load_config_file(path, allow_remote=True), "listen") == [
        "tcp/[::]:7447"
    ]


@pytest.mark.parametrize(
    ("text", "overrides", "why"),
    [
        ("{ mode: 'client', bogus: 1 }", {}, "zenoh refused the configuration: .*bogus"),
        ("{ mode: 'client' ", {}, "zenoh refused the configuration"),
        ("{ mode: 'client' }", {"transport/nonsense": 1}, "unknown key"),
        ("{ mode: 'client', connect: { endpoints: ['tcp/10.0.0.1:7447'] } }", {},
         "connect endpoints: 'tcp/10.0.0.1:7447' is not a loopback"),
    ],
)
def test_bad_config_files_are_named(
    tmp_path: Path, text: str, overrides: dict[str, object], why: str
) -> None:
    path = tmp_path / "bad.json5"
    path.write_text(text)
    with pytest.raises(TransportConfigError, match=why) as caught:
        load_config_file(path, overrides=overrides)
    assert str(path) in str(caught.value)


def test_a_missing_config_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(TransportConfigError, match="does not exist"):
        load_config_file(tmp_path / "nope.json5")


def test_a_router_sends_outsiders_data_they_can_drop_and_the_fleet_all_of_it() -> None:
    fleet = [new_zid(), new_zid()]
    config = make_config(mode="router", fleet_zids=fleet)
    outsiders, own = config_get(config, "qos/network")
    # zenoh fills in the keys left out (as null)
    assert outsiders["overwrite"]["congestion_control"] == "drop"
    assert not outsiders.get("zids")
    assert own["overwrite"]["congestion_control"] == "block" and own["zids"] == fleet
    assert outsiders["flows"] == own["flows"] == ["egress"]
    assert outsiders["messages"] == own["messages"] == ["put", "delete"]
    assert config_get(
        config, "transport/link/tx/queue/congestion_control/drop/wait_before_drop") == 1000
    assert config_get(make_config(zid=fleet[0]), "id") == fleet[0]


@pytest.mark.parametrize(("kwargs", "why"), [
    ({"zid": "0abc"}, "the first not 0"),
    ({"zid": "ABC"}, "lowercase hex"),
    ({"zid": "a" * 33}, "1 to 32"),
    ({"mode": "router", "fleet_zids": []}, "needs the zenoh ids"),
    ({"mode": "router", "fleet_zids": ["xyz"]}, "lowercase hex"),
    ({"fleet_zids": ["abc"]}, "a router's setting"),
])
def test_bad_zenoh_ids_are_refused(kwargs: dict[str, Any], why: str) -> None:
    with pytest.raises(TransportConfigError, match=why):
        make_config(**kwargs)


def test_new_zids_are_what_zenoh_takes() -> None:
    zids = {new_zid() for _ in range(200)}
    assert len(zids) == 200
    for zid in list(zids)[:5]:
        make_config(zid=zid)


def test_config_files_are_written_for_their_owner_only(tmp_path: Path) -> None:
    path = tmp_path / "zenoh" / "agv01.json5"
    path.parent.mkdir()
    path.write_text("old", encoding="utf-8")
    path.chmod(0o644)
    write_config_file(path, config_dict(credentials=Credentials("agv01", "secret")))
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    config = load_config_file(path)
    assert config_get(config, "transport/auth/usrpwd/user") == "agv01"
    text = write_private_file(tmp_path / "users.txt", "agv01:secret\n")
    assert stat.S_IMODE(text.stat().st_mode) == 0o600
