"""The site access-control section: each role's rules, and roster refusals."""

from __future__ import annotations

import json
from typing import Any

import pytest

from fleet.transport import SiteRoster, TransportConfigError, make_config, site_access_control

ROSTER = SiteRoster(site="plant", manufacturer="acme", agents=("agv-1", "agv-2"))


def _rules_of(acl: dict[str, Any], policy_id: str) -> list[dict[str, Any]]:
    (policy,) = [p for p in acl["policies"] if p["id"] == policy_id]
    by_id = {r["id"]: r for r in acl["rules"]}
    return [by_id[rule_id] for rule_id in policy["rules"]]


def _allowed(rules: list[dict[str, Any]], flow: str, message: str) -> set[str]:
    return {
        key
        for rule in rules
        if flow in rule["flows"] and message in rule["messages"]
        for key in rule["key_exprs"]
    }


def test_everything_is_denied_unless_allowed() -> None:
    acl = site_access_control(ROSTER)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert all(rule["permission"] == "allow" for rule in acl["rules"])
    make_config(mode="router", access_control=acl)  # zenoh accepts the section


# What every agent reads of the others: visualization and connection, paths, intents.
PEERS = {"uagv/v2/*/*/visualization", "uagv/v2/*/*/connection", "fleet/plant/agents/*/path",
         "fleet/plant/traffic/*/intent"}


def test_an_agent_publishes_and_receives_only_its_own_topics() -> None:
    rules = _rules_of(site_access_control(ROSTER), "agent agv-1")
    own = "uagv/v2/acme/agv-1"
    assert _allowed(rules, "ingress", "put") == {
        f"{own}/state", f"{own}/visualization", f"{own}/connection", f"{own}/factsheet",
        "fleet/plant/traffic/agv-1/intent", "fleet/plant/traffic/agv-1/waits",
        "fleet/plant/agents/agv-1/path",
    }
    assert _allowed(rules, "ingress", "liveliness_token") == {f"{own}/connection"}
    assert _allowed(rules, "ingress", "declare_subscriber") == {
        f"{own}/order", f"{own}/instantActions", "fleet/plant/dispatcher/alive", *PEERS
    }
    assert _allowed(rules, "egress", "put") == {
        f"{own}/order", f"{own}/instantActions", "fleet/plant/dispatcher/alive", *PEERS
    }
    assert _allowed(rules, "ingress", "query") == {"fleet/plant/traffic/agv-1/lease"}
    assert _allowed(rules, "ingress", "declare_queryable") == set()


def test_traffic_topics_an_agent_shares_only_its_own_and_the_dispatcher_serves_leases() -> None:
    acl = site_access_control(ROSTER)
    agent = _rules_of(acl, "agent agv-1")
    shared = _allowed(agent, "ingress", "put")
    assert "fleet/plant/traffic/agv-2/intent" not in shared
    assert not any("agv-2" in key or "*" in key for key in shared)
    assert _allowed(agent, "egress", "reply") == {"fleet/plant/traffic/agv-1/lease"}
    dispatcher = _rules_of(acl, "dispatchers")
    assert _allowed(dispatcher, "ingress", "declare_queryable") == {
        "fleet/plant/jobs/**", "fleet/plant/agvs/*", "fleet/plant/traffic/*/lease",
        "fleet/plant/dispatcher/report"
    }
    assert "fleet/plant/traffic/*/waits" in _allowed(dispatcher, "ingress", "declare_subscriber")
    assert _allowed(dispatcher, "ingress", "put") & {"fleet/plant/traffic/*/intent"} == set()
    assert "fleet/plant/dispatcher/report" in _allowed(_rules_of(acl, "operators"), "ingress",
                                                       "query")


def test_only_dispatchers_publish_orders_and_only_operators_query_jobs() -> None:
    acl = site_access_control(ROSTER)
    policies = [p["id"] for p in acl["policies"]]
    assert policies == ["agent agv-1", "agent agv-2", "dispatchers", "operators", "viewers"]
    orders = {
        pid: _allowed(_rules_of(acl, pid), "ingress", "put") & {
            "uagv/v2/*/*/order", "uagv/v2/*/*/instantActions"
        }
        for pid in policies
    }
    assert {pid for pid, keys in orders.items() if keys} == {"dispatchers"}
    queries = {pid for pid in policies
               if _allowed(_rules_of(acl, pid), "ingress", "query") & {"fleet/plant/jobs/**"}}
    assert queries == {"operators"}
    assert _allowed(_rules_of(acl, "viewers"), "ingress", "put") == set()


@pytest.mark.parametrize(
    ("identities", "subject_keys"),
    [
        ("usernames", [["usernames"]]),
        ("cert_common_names", [["cert_common_names"]]),
        ("both", [["usernames"], ["cert_common_names"]]),
    ],
)
def test_subjects_by_user_name_or_certificate(
    identities: str, subject_keys: list[list[str]]
) -> None:
    roster = SiteRoster(site="plant", manufacturer="acme", agents=("agv-1",),
                        identities=identities)  # type: ignore[arg-type]
    acl = site_access_control(roster)
    (policy,) = [p for p in acl["policies"] if p["id"] == "agent agv-1"]
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert [sorted(set(subjects[s]) - {"id"}) for s in policy["subjects"]] == subject_keys
    assert all(subjects[s].get(k[0]) == ["agv-1"] for s, k in zip(policy["subjects"],
                                                                    subject_keys, strict=True))


@pytest.mark.parametrize(
    ("kwargs", "why"),
    [
        ({"site": "plant/1"}, "site 'plant/1' may hold only"),
        ({"manufacturer": "acme*"}, "manufacturer 'acme\\*' may hold only"),
        ({"agents": ("agv 1",)}, "name 'agv 1' may hold only"),
        ({"agents": ("agv-1", "agv-1")}, "agv-1 appear"),
        ({"agents": ("dispatcher",)}, "dispatcher appear"),
        ({"identities": "tokens"}, "identities 'tokens' is unknown"),
    ],
)
def test_bad_rosters_are_refused(kwargs: dict[str, Any], why: str) -> None:
    fields: dict[str, Any] = {"site": "plant", "manufacturer": "acme", "agents": ("agv-1",)}
    with pytest.raises(TransportConfigError, match=why):
        SiteRoster(**{**fields, **kwargs})


def test_the_acl_command_prints_the_section(capsys: pytest.CaptureFixture[str]) -> None:
    from agvfleet.cli import main

    status = main(["acl", "plant", "--manufacturer", "acme", "--agent", "agv-1",
                   "--agent", "agv-2", "--operator", "alice"])
    assert status == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == {"access_control": site_access_control(
        SiteRoster(site="plant", manufacturer="acme", agents=("agv-1", "agv-2"),
                   operators=("alice",))
    )}


def test_the_acl_command_names_a_bad_roster(capsys: pytest.CaptureFixture[str]) -> None:
    from agvfleet.cli import main

    assert main(["acl", "plant", "--manufacturer", "acme", "--agent", "agv/1"]) == 1
    assert "agvfleet acl: ACL roster: name 'agv/1' may hold only" in capsys.readouterr().err


SIM_ROSTER = SiteRoster(site="plant", manufacturer="acme", agents=("agv-1", "agv-2"),
                        worlds=("world",))


def test_without_a_world_nothing_of_the_simulation_is_allowed() -> None:
    acl = site_access_control(ROSTER)
    assert not any("/sim" in key for rule in acl["rules"] for key in rule["key_exprs"])
    assert not any(p["id"] == "worlds" for p in acl["policies"])


def test_in_simulation_each_agent_steps_only_for_itself_and_the_world_drives_the_clock() -> None:
    acl = site_access_control(SIM_ROSTER)
    make_config(mode="router", access_control=acl)  # zenoh accepts the section
    sim = "fleet/plant/sim"
    agent = _rules_of(acl, "agent agv-1")
    assert {k for k in _allowed(agent, "ingress", "put") if "/sim/" in k} == {
        f"{sim}/agv/agv-1/stepped", f"{sim}/agv/agv-1/command"}
    assert {k for k in _allowed(agent, "egress", "put") if "/sim/" in k} == {
        f"{sim}/agv/agv-1/obs", f"{sim}/clock", f"{sim}/dispatched", f"{sim}/dispatcher"}
    world = _rules_of(acl, "worlds")
    assert _allowed(world, "ingress", "put") == {
        f"{sim}/clock", f"{sim}/world", f"{sim}/kpis", f"{sim}/agv/*/obs"}
    assert _allowed(world, "ingress", "declare_queryable") == {f"{sim}/clock"}
    assert _allowed(world, "ingress", "query") == {"fleet/plant/jobs/**",
                                                   "fleet/plant/dispatcher/report"}
    dispatcher = _rules_of(acl, "dispatchers")
    assert {k for k in _allowed(dispatcher, "ingress", "put") if "/sim/" in k} == {
        f"{sim}/dispatched"}
    assert _allowed(dispatcher, "ingress", "liveliness_token") == {
        "fleet/plant/dispatcher/alive", f"{sim}/dispatcher"}
    # nobody but the dispatcher publishes orders, in simulation too
    for policy in acl["policies"]:
        if policy["id"] != "dispatchers":
            assert not any(k.endswith(("/order", "/instantActions"))
                           for k in _allowed(_rules_of(acl, policy["id"]), "ingress", "put"))


def test_a_world_named_twice_is_refused() -> None:
    with pytest.raises(TransportConfigError, match="appear"):
        SiteRoster(site="plant", manufacturer="acme", agents=("world",), worlds=("world",))
