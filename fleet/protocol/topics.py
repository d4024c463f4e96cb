"""Zenoh key expressions of the fleet: the VDA 5050 topics and the job API.

VDA 5050 topics (§6.3, with the suggested levels ``interfaceName/majorVersion/
manufacturer/serialNumber/topic``) and the fleet's own keys::

    uagv/v2/{manufacturer}/{serialNumber}/{order|instantActions|state|visualization|connection|factsheet}
    fleet/{site}/jobs/submit | fleet/{site}/jobs/{jobId} | fleet/{site}/jobs/cancel
    fleet/{site}/jobs/list   | fleet/{site}/jobs/recover | fleet/{site}/dispatcher/alive
    fleet/{site}/sim/**

Every identifier put into a key is checked by :func:`~fleet.protocol.wire.check_identifier`
(VDA 5050's ID characters, no '/', '*', '$', '#', '?'), so a serial number can never
widen a subscription or reach another AGV's topic. Job ids share one level with the
words ``submit``, ``cancel``, ``list`` and ``recover``, so those can never be job ids.

Example: ``agv_topic("acme", "agv-07", Subtopic.STATE)`` is ``"uagv/v2/acme/agv-07/state"``.
"""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple

from fleet.protocol.errors import KeyExprError
from fleet.protocol.wire import check_identifier

__all__ = [
    "INTERFACE_NAME",
    "MAJOR_VERSION",
    "RESERVED_AGV_WORDS",
    "RESERVED_JOB_WORDS",
    "AgvTopic",
    "Subtopic",
    "agv_topic",
    "agv_topic_pattern",
    "agvs_command_key",
    "agvs_list_key",
    "agvs_pattern",
    "agvs_status_key",
    "dispatcher_alive_key",
    "job_key",
    "jobs_cancel_key",
    "jobs_list_key",
    "jobs_recover_key",
    "jobs_status_pattern",
    "jobs_submit_key",
    "parse_agv_topic",
    "sim_key",
    "sim_pattern",
]

INTERFACE_NAME = "uagv"
MAJOR_VERSION = "v2"
RESERVED_JOB_WORDS = frozenset({"submit", "cancel", "list", "recover"})
RESERVED_AGV_WORDS = frozenset({"command", "list"})


class Subtopic(StrEnum):
    """The last level of a VDA 5050 topic (§6.5)."""

    ORDER = "order"                      # master control -> AGV
    INSTANT_ACTIONS = "instantActions"   # master control -> AGV
    STATE = "state"                      # AGV -> master control
    VISUALIZATION = "visualization"      # AGV -> visualisation
    CONNECTION = "connection"            # AGV / liveliness -> master control
    FACTSHEET = "factsheet"              # AGV -> master control


class AgvTopic(NamedTuple):
    """A parsed VDA 5050 topic."""

    manufacturer: str
    serial_number: str
    subtopic: Subtopic


def agv_topic(manufacturer: str, serial_number: str, subtopic: Subtopic | str) -> str:
    """The key expression of one AGV's topic; raises KeyExprError for a bad identifier."""
    check_identifier("manufacturer", manufacturer)
    check_identifier("serialNumber", serial_number)
    sub = _subtopic(subtopic)
    return f"{INTERFACE_NAME}/{MAJOR_VERSION}/{manufacturer}/{serial_number}/{sub}"


def agv_topic_pattern(
    subtopic: Subtopic | str, manufacturer: str | None = None, serial_number: str | None = None
) -> str:
    """A subscription pattern: ``None`` for the manufacturer or serial number means any.

    Example: ``agv_topic_pattern(Subtopic.STATE)`` is ``"uagv/v2/*/*/state"``.
    """
    man = "*" if manufacturer is None else check_identifier("manufacturer", manufacturer)
    serial = "*" if serial_number is None else check_identifier("serialNumber", serial_number)
    return f"{INTERFACE_NAME}/{MAJOR_VERSION}/{man}/{serial}/{_subtopic(subtopic)}"


def parse_agv_topic(key: str) -> AgvTopic:
    """Split a received VDA 5050 key expression; raises KeyExprError if it is not one."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != INTERFACE_NAME or parts[1] != MAJOR_VERSION:
        raise KeyExprError(
            "topic",
            str(key),
            f"is not {INTERFACE_NAME}/{MAJOR_VERSION}/<manufacturer>/<serialNumber>/<topic>",
        )
    manufacturer = check_identifier("manufacturer", parts[2])
    serial = check_identifier("serialNumber", parts[3])
    return AgvTopic(manufacturer, serial, _subtopic(parts[4]))


def _subtopic(value: Subtopic | str) -> Subtopic:
    try:
        return Subtopic(value)
    except ValueError:
        names = ", ".join(s.value for s in Subtopic)
        raise KeyExprError("topic", str(value), f"is not a VDA 5050 topic ({names})") from None


# -- fleet services -------------------------------------------------------------------------


def _site(site: str) -> str:
    return f"fleet/{check_identifier('site', site)}"


def jobs_submit_key(site: str) -> str:
    """Queryable: a JobSubmit in, a JobSubmitReply out."""
    return f"{_site(site)}/jobs/submit"


def jobs_cancel_key(site: str) -> str:
    """Queryable: a JobCancel in, a JobCancelReply out."""
    return f"{_site(site)}/jobs/cancel"


def jobs_recover_key(site: str) -> str:
    """Queryable: a JobRecover (an operator's decision on a RECOVERY job) in, a
    JobRecoverReply out."""
    return f"{_site(site)}/jobs/recover"


def jobs_list_key(site: str) -> str:
    """Queryable: a JobList in, a JobListReply out."""
    return f"{_site(site)}/jobs/list"


def job_key(site: str, job_id: str) -> str:
    """One job's status: published on every change, and a queryable (JobStatusReply)."""
    check_identifier("jobId", job_id)
    if job_id in RESERVED_JOB_WORDS:
        raise KeyExprError("jobId", job_id, "is reserved for a job-API service key")
    return f"{_site(site)}/jobs/{job_id}"


def jobs_status_pattern(site: str) -> str:
    """Subscribe to every job's status (also matches the three service keys; filter them)."""
    return f"{_site(site)}/jobs/*"


def agvs_list_key(site: str) -> str:
    """Queryable: an AgvList in (or nothing), an AgvListReply out."""
    return f"{_site(site)}/agvs/list"


def agvs_command_key(site: str) -> str:
    """Queryable: an AgvCommand in, an AgvCommandReply out."""
    return f"{_site(site)}/agvs/command"


def agvs_status_key(site: str, serial: str) -> str:
    """Queryable: one AGV's AgvStatusReply."""
    check_identifier("serialNumber", serial)
    if serial in RESERVED_AGV_WORDS:
        raise KeyExprError("serialNumber", serial, "is reserved for an AGV-API service key")
    return f"{_site(site)}/agvs/{serial}"


def agvs_pattern(site: str) -> str:
    """The dispatcher's queryable for the AGV API: ``fleet/{site}/agvs/*``."""
    return f"{_site(site)}/agvs/*"


def dispatcher_alive_key(site: str) -> str:
    """The dispatcher's liveliness token."""
    return f"{_site(site)}/dispatcher/alive"


def sim_key(site: str, *levels: str) -> str:
    """A key under ``fleet/{site}/sim/``, e.g. ``sim_key("plant", "clock")``."""
    if not levels:
        raise KeyExprError("sim key", "", "needs at least one level below sim/")
    checked = [check_identifier("sim key level", level) for level in levels]
    return f"{_site(site)}/sim/" + "/".join(checked)


def sim_pattern(site: str) -> str:
    """Everything between the world and the agents of one site: ``fleet/{site}/sim/**``."""
    return f"{_site(site)}/sim/**"
