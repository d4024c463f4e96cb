"""The zenoh access-control section for one site's router.

    acl = site_access_control(SiteRoster(site="plant", manufacturer="acme",
                                         agents=("agv-001", "agv-002")))
    make_config(mode="router", users_file=..., access_control=acl)

Everything is denied unless a rule allows it (``default_permission: deny``). The router applies
the rules to each session by the subject it authenticated as: a user name (usrpwd) and/or the
common name of its client certificate (mutual TLS). Roles:

- agent S (one per vehicle; S is its serial number and its user name / certificate CN):
  publishes only ``uagv/v2/{manufacturer}/S/{state,visualization,connection,factsheet}``,
  the liveliness token on ``.../S/connection``, and for traffic coordination its own
  ``fleet/{site}/traffic/S/{intent,waits}`` and ``fleet/{site}/agents/S/path``; receives only
  ``.../S/order`` and ``.../S/instantActions``; asks for zone leases on
  ``fleet/{site}/traffic/S/lease`` only; reads the other vehicles' visualization and
  connection (topic and token), paths and intents; may watch the dispatcher's liveliness
  token.
- dispatcher: the only publisher of orders and instant actions; reads every vehicle topic and
  token and the agents' wait reports; serves ``fleet/{site}/jobs/**``, the AGV API
  ``fleet/{site}/agvs/*``, the zone leases (``fleet/{site}/traffic/*/lease``) and its report
  (``fleet/{site}/dispatcher/report``),
  publishes job states; holds the ``fleet/{site}/dispatcher/alive`` token.
- operator: queries ``fleet/{site}/jobs/**`` (submit, status, cancel, list), the AGV API
  ``fleet/{site}/agvs/*`` (list, status, commands) and the
  dispatcher's report, and reads everything a viewer reads.
- viewer: reads ``uagv/v2/**`` and ``fleet/{site}/**`` and their tokens; sends nothing.
- world (a simulated site only, ``worlds`` in the roster): publishes the simulation's clock,
  world, KPIs and every vehicle's observation under ``fleet/{site}/sim/``, serves the clock,
  reads the agents' commands and every vehicle's and the dispatcher's tokens, and submits jobs
  and asks for the dispatcher's report as an operator does. With a world in the roster, agent
  S also reads its own observation, the clock and the dispatcher's stepping
  (``.../sim/dispatched``, the ``.../sim/dispatcher`` token) and publishes only its own
  ``.../sim/agv/S/stepped`` and ``.../command``; the dispatcher reads the clock and every
  agent's ``stepped``, publishes ``.../sim/dispatched`` and holds ``.../sim/dispatcher``.

zenoh ACL flows are seen from the router: ``ingress`` is a message from the subject into the
router, ``egress`` one from the router out to the subject. So "publish" is an ingress put,
"receive" an ingress declare_subscriber plus an egress put, "serve" an ingress
declare_queryable plus egress query plus ingress reply, "query" an ingress query plus an egress
reply. A node learns of the subscribers or queryables it could reach (``matching_status``,
:func:`fleet.transport.wait_for_subscriber`) through egress declare_subscriber /
declare_queryable. zenoh refuses a declaration wider than the key a rule allows (it does not
narrow it): a subscription to ``uagv/v2/*/*/state`` reaches an agent only through a rule on
``uagv/v2/**``, so those egress rules are wide (they reveal key expressions, never data),
and nodes subscribe with patterns inside the keys they may receive: the dispatcher with
``uagv/v2/*/*/state``, an agent with its own ``.../order`` (``uagv/v2/*/*/order`` is refused).
There are no per-user templates in zenoh's ACL, so each agent gets its own rules: a roster of
100 vehicles gives about 500 rules, which the router checks once per declaration.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass
from typing import Any, Literal

from fleet.transport.errors import TransportConfigError

__all__ = [
    "AGENT_INBOX",
    "AGENT_OUTBOX",
    "AGENT_TRAFFIC",
    "PEER_TOPICS",
    "Identities",
    "SiteRoster",
    "site_access_control",
]

# VDA 5050 topics an agent publishes, and those it receives, under uagv/v2/{manufacturer}/{serial}.
AGENT_OUTBOX = ("state", "visualization", "connection", "factsheet")
AGENT_INBOX = ("order", "instantActions")
# What an agent shares for traffic coordination, under fleet/{site}/traffic/{serial}.
AGENT_TRAFFIC = ("intent", "waits")
# The other vehicles' VDA 5050 topics an agent reads (and the tokens on them).
PEER_TOPICS = ("visualization", "connection")

Identities = Literal["usernames", "cert_common_names", "both"]

# One key-expression chunk: no '/', no wildcard or selector characters, no spaces.
_CHUNK = re.compile(r"^[A-Za-z0-9._-]+$")


@dataclass(frozen=True)
class SiteRoster:
    """Who may connect to one site's router, by role; names are user names / certificate CNs."""

    site: str
    manufacturer: str
    agents: tuple[str, ...]
    dispatchers: tuple[str, ...] = ("dispatcher",)
    operators: tuple[str, ...] = ("operator",)
    viewers: tuple[str, ...] = ("viewer",)
    # The simulated world's processes (none on a real site).
    worlds: tuple[str, ...] = ()
    # How the router knows each name: user names (usrpwd), certificate CNs (mTLS), or both.
    identities: Identities = "usernames"

    def __post_init__(self) -> None:
        for label, value in (("site", self.site), ("manufacturer", self.manufacturer)):
            if not _CHUNK.match(value):
                raise TransportConfigError(
                    f"ACL roster: {label} {value!r} may hold only letters, digits, '.', '_', '-'"
                )
        names = [*self.agents, *self.dispatchers, *self.operators, *self.viewers,
                 *self.worlds]
        for name in names:
            if not _CHUNK.match(name):
                raise TransportConfigError(
                    f"ACL roster: name {name!r} may hold only letters, digits, '.', '_', '-'"
                )
        repeated = sorted(name for name, count in Counter(names).items() if count > 1)
        if repeated:
            raise TransportConfigError(
                f"ACL roster: {', '.join(repeated)} appear(s) in more than one place"
            )
        if self.identities not in ("usernames", "cert_common_names", "both"):
            raise TransportConfigError(f"ACL roster: identities {self.identities!r} is unknown")


def _rule(
    rule_id: str, flow: str, messages: list[str], key_exprs: list[str]
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": key_exprs,
    }


def _read_rules(prefix: str, keys: list[str]) -> list[dict[str, Any]]:
    """Rules to subscribe to, receive, and watch the liveliness tokens of ``keys``."""
    return [
        _rule(f"{prefix} subscribes", "ingress",
              ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"], keys),
        _rule(f"{prefix} receives", "egress", ["put", "delete", "liveliness_token"], keys),
    ]


def _query_rules(prefix: str, keys: list[str]) -> list[dict[str, Any]]:
    """Rules to ask the queryables of ``keys`` and get their answers."""
    return [
        _rule(f"{prefix} asks", "ingress", ["query"], keys),
        _rule(f"{prefix} gets answers", "egress", ["reply", "declare_queryable"], keys),
    ]


def site_access_control(roster: SiteRoster) -> dict[str, Any]:
    """The ``access_control`` section (rules, subjects, policies) for ``roster``'s site."""
    vda = f"uagv/v2/{roster.manufacturer}"
    fleet = f"fleet/{roster.site}"
    jobs = f"{fleet}/jobs/**"
    agvs = f"{fleet}/agvs/*"
    alive = f"{fleet}/dispatcher/alive"
    report = f"{fleet}/dispatcher/report"
    leases = f"{fleet}/traffic/*/lease"
    sim = f"{fleet}/sim"
    simulated = bool(roster.worlds)
    rules: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []

    def subject_ids(name: str) -> list[str]:
        ids = []
        if roster.identities in ("usernames", "both"):
            subjects.append({"id": f"user {name}", "usernames": [name]})
            ids.append(f"user {name}")
        if roster.identities in ("cert_common_names", "both"):
            subjects.append({"id": f"certificate {name}", "cert_common_names": [name]})
            ids.append(f"certificate {name}")
        return ids

    def policy(policy_id: str, names: tuple[str, ...], rule_ids: list[str]) -> None:
        ids = [subject for name in names for subject in subject_ids(name)]
        if ids:
            policies.append({"id": policy_id, "rules": rule_ids, "subjects": ids})

    # Shared by all agents: the dispatcher's liveliness token; the other vehicles as they
    # show themselves (patterns as the agent subscribes: uagv/v2/*/*/visualization).
    rules += _read_rules("agents watch the dispatcher:", [alive])
    rules += _read_rules("agents watch each other:", [
        *(f"uagv/v2/*/*/{topic}" for topic in PEER_TOPICS), f"{fleet}/agents/*/path",
        f"{fleet}/traffic/*/intent"])
    if simulated:
        rules += _read_rules("agents follow the world:", [
            f"{sim}/clock", f"{sim}/dispatched", f"{sim}/dispatcher"])
        rules += _query_rules("agents ask the world's clock:", [f"{sim}/clock"])
    agent_shared = [r["id"] for r in rules]
    for serial in roster.agents:
        own = f"{vda}/{serial}"
        outbox = [f"{own}/{topic}" for topic in AGENT_OUTBOX]
        inbox = [f"{own}/{topic}" for topic in AGENT_INBOX]
        shared = [f"{fleet}/traffic/{serial}/{what}" for what in AGENT_TRAFFIC]
        lease = f"{fleet}/traffic/{serial}/lease"
        mine = [
            _rule(f"agent {serial} publishes its own topics", "ingress", ["put", "delete"], outbox),
            _rule(f"agent {serial} shares its path and traffic", "ingress", ["put", "delete"],
                  [*shared, f"{fleet}/agents/{serial}/path"]),
            _rule(f"agent {serial} asks for its zone leases", "ingress", ["query"], [lease]),
            _rule(f"agent {serial} gets its lease answers", "egress", ["reply"], [lease]),
            # the dispatcher's queryable is declared on the pattern: learning of it takes a
            # rule that wide (it reveals a key expression, never an answer)
            _rule(f"agent {serial} learns who serves leases", "egress", ["declare_queryable"],
                  [leases]),
            _rule(f"agent {serial} learns who listens to it", "egress",
                  ["declare_subscriber"], ["uagv/v2/**", f"{fleet}/traffic/**",
                                           f"{fleet}/agents/**"]),
            _rule(f"agent {serial} holds its connection token", "ingress",
                  ["liveliness_token"], [f"{own}/connection"]),
            _rule(f"agent {serial} subscribes to its orders", "ingress",
                  ["declare_subscriber"], inbox),
            _rule(f"agent {serial} receives its orders", "egress", ["put", "delete"], inbox),
        ]
        if simulated:
            mine += [
                _rule(f"agent {serial} reports its simulated steps", "ingress",
                      ["put", "delete"], [f"{sim}/agv/{serial}/stepped",
                                          f"{sim}/agv/{serial}/command"]),
                *_read_rules(f"agent {serial} reads its observation:",
                             [f"{sim}/agv/{serial}/obs"]),
                _rule(f"agent {serial} learns who follows its steps", "egress",
                      ["declare_subscriber"], [f"{sim}/**"]),
            ]
        rules += mine
        policy(f"agent {serial}", (serial,), agent_shared + [r["id"] for r in mine])

    # The fleet-wide roles see every manufacturer's vehicles (a site may run several), and
    # their patterns are wide because zenoh refuses a subscription wider than the rule's key
    # rather than narrowing it: the dispatcher subscribes to uagv/v2/*/*/state.
    vehicles_in = [f"uagv/v2/*/*/{topic}" for topic in AGENT_INBOX]
    dispatcher = [
        _rule("dispatcher publishes orders and job states", "ingress", ["put", "delete"],
              [*vehicles_in, jobs]),
        _rule("dispatcher learns who listens to it", "egress", ["declare_subscriber"],
              ["uagv/v2/**", f"{fleet}/**"]),
        _rule("dispatcher holds its liveliness token", "ingress", ["liveliness_token"], [alive]),
        _rule("dispatcher serves the job and AGV APIs", "ingress",
              ["declare_queryable", "reply"], [jobs, agvs]),
        _rule("dispatcher is asked the job and AGV APIs", "egress", ["query"], [jobs, agvs]),
        _rule("dispatcher serves zone leases and its report", "ingress",
              ["declare_queryable", "reply"], [leases, report]),
        _rule("dispatcher is asked for leases and its report", "egress", ["query"],
              [leases, report]),
        *_read_rules("dispatcher reads vehicles:", ["uagv/v2/**"]),
        *_read_rules("dispatcher reads wait reports:", [f"{fleet}/traffic/*/waits"]),
    ]
    if simulated:
        dispatcher += [
            _rule("dispatcher reports its simulated ticks", "ingress", ["put", "delete"],
                  [f"{sim}/dispatched"]),
            _rule("dispatcher holds its simulation token", "ingress", ["liveliness_token"],
                  [f"{sim}/dispatcher"]),
            *_read_rules("dispatcher follows the world:",
                         [f"{sim}/clock", f"{sim}/agv/*/stepped"]),
            *_query_rules("dispatcher asks the world's clock:", [f"{sim}/clock"]),
        ]
    rules += dispatcher
    policy("dispatchers", roster.dispatchers, [r["id"] for r in dispatcher])

    viewer = _read_rules("viewers read everything:", ["uagv/v2/**", f"{fleet}/**"])
    rules += viewer
    operator = [
        _rule("operators query the job and AGV APIs", "ingress", ["query"],
              [jobs, agvs, report]),
        _rule("operators get job and AGV API replies", "egress",
              ["reply", "declare_queryable"], [jobs, agvs, report]),
    ]
    rules += operator
    policy("operators", roster.operators, [r["id"] for r in operator + viewer])
    policy("viewers", roster.viewers, [r["id"] for r in viewer])
    if simulated:
        world = [
            _rule("world publishes the simulation", "ingress", ["put", "delete"],
                  [f"{sim}/clock", f"{sim}/world", f"{sim}/kpis", f"{sim}/agv/*/obs"]),
            _rule("world serves its clock", "ingress", ["declare_queryable", "reply"],
                  [f"{sim}/clock"]),
            _rule("world is asked its clock", "egress", ["query"], [f"{sim}/clock"]),
            _rule("world learns who listens to it", "egress", ["declare_subscriber"],
                  ["uagv/v2/**", f"{fleet}/**"]),
            *_read_rules("world reads the commands and tokens:", [
                f"{sim}/agv/*/command", f"{sim}/dispatcher", "uagv/v2/*/*/connection",
                alive]),
            *_query_rules("world submits jobs and asks for the report:", [jobs, report]),
        ]
        rules += world
        policy("worlds", roster.worlds, [r["id"] for r in world])
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }
