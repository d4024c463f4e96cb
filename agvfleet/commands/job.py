"""``agvfleet job submit|status|cancel|list|recover``: the job API of a running dispatcher,
over zenoh.

    agvfleet job submit --pickup roll-store --dropoff press-1-feed --mass 900
    agvfleet job status j-000001
    agvfleet job cancel j-000001 --reason "press down"
    agvfleet job list --state QUEUED --state ASSIGNED --json
    agvfleet job list ~/plant/mine.yaml          # the dispatcher of the site in that file
    agvfleet job recover j-000001 delivered --by "Anna (shift lead)" --note "found on agv03"

Times are printed as ISO 8601 UTC (``2024-01-01T00:12:30.000Z``: site time 0 is
:data:`fleet.protocol.SITE_EPOCH`), also with ``--json``, where the wire has site seconds;
``--release`` and ``--deadline`` take such a time or site seconds. Priorities run 0..10,
higher is more urgent (default 5), as in site files.

Each is one zenoh query to ``fleet/{site}/jobs/...``, where the site is the one named by
the SITE argument or ``--site``: a site file (its ``name:`` is used) or a site's name. A
refusal prints the dispatcher's reason with its code (``unknown_station``,
``not_cancellable``...) and exits with status 1; so does a dispatcher that does not answer,
with what to check, and a router that does not answer within 2 s, naming its endpoint.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from datetime import datetime
from typing import Any

from agvfleet.cli import DefaultsHelpFormatter, UserError
from agvfleet.commands.dispatcher_query import ask_dispatcher, first_line, raise_refusal
from agvfleet.commands.options import add_connection_arguments, site_name
from fleet.jobs import DEFAULT_PRIORITY, PRIORITY_MAX, JobState
from fleet.kinds import JobKind
from fleet.protocol import (
    SITE_EPOCH,
    JobCancel,
    JobCancelReply,
    JobList,
    JobListReply,
    JobRecover,
    JobRecoverReply,
    JobStatus,
    JobStatusReply,
    JobSubmit,
    JobSubmitReply,
    ProtocolError,
    format_timestamp,
    job_key,
    jobs_cancel_key,
    jobs_list_key,
    jobs_recover_key,
    jobs_submit_key,
    site_timestamp,
)

__all__ = ["iso_time", "register", "run"]

# Bound on reaching the router, s: a person waits at the terminal.
_CONNECT_S = 2.0


def register(sub: Any) -> None:
    """Add the ``job`` sub-command and its actions."""
    p = sub.add_parser("job",
                       description="Talk to the site's dispatcher through its job API.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("site_arg", nargs="?", default=None, metavar="SITE",
                       help="the site: a site file (its name is read from it) or a site's "
                            "name (default: --site)")
        q.add_argument("--site", default=os.environ.get("AGVFLEET_SITE", "printing-factory"),
                       help="the same as SITE (default: $AGVFLEET_SITE or printing-factory)")
        q.add_argument("--json", action="store_true", help="print the reply as JSON")
        add_connection_arguments(q)
        q.set_defaults(func=run)

    def action(name: str, text: str) -> argparse.ArgumentParser:
        q: argparse.ArgumentParser = actions.add_parser(
            name, help=text, description=text[0].upper() + text[1:] + ".",
            formatter_class=DefaultsHelpFormatter)
        return q

    s = action("submit", "submit a transport job")
    s.add_argument("--pickup", required=True, help="pickup station name")
    s.add_argument("--dropoff", required=True, help="drop-off station name")
    s.add_argument("--mass", type=float, default=500.0, metavar="KG",
                   help="the load's mass in kg (default 500)")
    s.add_argument("--load-type", default="pallet", help="the load's type (default pallet)")
    s.add_argument("--kind", choices=[k.value for k in JobKind], default=JobKind.GENERIC.value,
                   help="what the job is for")
    s.add_argument("--priority", type=int, default=DEFAULT_PRIORITY, metavar="0..10",
                   help=f"0 (routine) to {PRIORITY_MAX} (most urgent), as in site files")
    s.add_argument("--client-id", default=None, help="idempotency key: resubmitting is safe")
    s.add_argument("--release", type=_site_time, default="0", metavar="TIME",
                   help="when the load is ready: ISO 8601 UTC (2024-01-01T08:00:00Z) or site "
                        "seconds (default 0: now)")
    s.add_argument("--deadline", type=_site_time, default=None, metavar="TIME",
                   help="when it should be dropped: ISO 8601 UTC or site seconds")
    common(s)
    st = action("status", "one job's state")
    st.add_argument("job_id")
    common(st)
    c = action("cancel", "cancel a job not yet picked up")
    c.add_argument("job_id")
    c.add_argument("--reason", default=None, help="why, for the job's record")
    common(c)
    r = action("recover", "decide a job in RECOVERY: what was found of its load")
    r.description = ("Close a job in RECOVERY (its AGV was lost with the load perhaps on "
                     "board) as found: delivered -> DONE, returned (taken back by hand) -> "
                     "CANCELLED, lost -> FAILED. The decision is stored with --by; the AGV "
                     "that had the job takes jobs again only after it.")
    r.add_argument("job_id")
    r.add_argument("outcome", choices=["delivered", "returned", "lost"])
    r.add_argument("--by", required=True, help="who decides (stored with the transition)")
    r.add_argument("--note", default=None, help="what was found, where")
    common(r)
    ls = action("list", "list jobs, oldest first")
    ls.add_argument("--state", action="append", choices=[j.value for j in JobState],
                    help="only jobs in this state (repeatable)")
    ls.add_argument("--agv", default=None, help="only jobs of this AGV")
    ls.add_argument("--limit", type=int, default=100, help="at most this many (1..1000)")
    common(ls)


def _site_time(text: str) -> float:
    """argparse ``type=``: an ISO 8601 UTC time or site seconds -> site seconds."""
    try:
        seconds = float(text)
    except ValueError:
        try:
            when = datetime.fromisoformat(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a time: ISO 8601 UTC (2024-01-01T08:00:00Z) or site "
                "seconds") from None
        if when.tzinfo is None:
            raise argparse.ArgumentTypeError(f"{text!r} has no time zone: end it with Z "
                                             "(UTC)") from None
        seconds = (when - SITE_EPOCH).total_seconds()
    if not (math.isfinite(seconds) and seconds >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} is before site time 0 "
                                         f"({iso_time(0.0)})")
    return seconds


def iso_time(seconds: float) -> str:
    """Site time ``seconds`` as ISO 8601 UTC, milliseconds, 'Z'."""
    return format_timestamp(site_timestamp(seconds))


# the fields of a job (wire: site seconds) printed as ISO 8601 times
_TIME_FIELDS = ("release_time", "deadline", "created_at", "updated_at")


def _iso_job(job: dict[str, Any]) -> dict[str, Any]:
    """A job's wire JSON with its times as ISO 8601 UTC."""
    out = dict(job)
    for name in _TIME_FIELDS:
        if isinstance(out.get(name), int | float):
            out[name] = iso_time(float(out[name]))
    stamps = out.get("timestamps")
    if isinstance(stamps, dict):
        out["timestamps"] = {state: iso_time(float(t)) for state, t in stamps.items()}
    return out


def _iso_reply(reply: Any) -> str:
    """The reply's JSON, each job's times as ISO 8601 UTC."""
    data: dict[str, Any] = json.loads(reply.to_json())
    if isinstance(data.get("job"), dict):
        data["job"] = _iso_job(data["job"])
    if isinstance(data.get("jobs"), list):
        data["jobs"] = [_iso_job(j) for j in data["jobs"]]
    return json.dumps(data)


def _request(args: argparse.Namespace) -> tuple[str, bytes | None, type[Any]]:
    """The selector, payload and reply model of the action; UserError for bad input."""
    site = _site(args)
    try:
        if args.action == "submit":
            load = {"mass_kg": args.mass, "type": args.load_type}
            body = JobSubmit.model_validate({
                "client_id": args.client_id, "kind": args.kind, "pickup": args.pickup,
                "dropoff": args.dropoff, "priority": args.priority,
                "release_time": args.release, "deadline": args.deadline, "load": load})
            return jobs_submit_key(site), body.to_json(), JobSubmitReply
        if args.action == "status":
            return job_key(site, args.job_id), None, JobStatusReply
        if args.action == "cancel":
            cancel = JobCancel(job_id=args.job_id, reason=args.reason)
            return jobs_cancel_key(site), cancel.to_json(), JobCancelReply
        if args.action == "recover":
            decision = JobRecover(job_id=args.job_id, outcome=args.outcome, by=args.by,
                                  note=args.note)
            return jobs_recover_key(site), decision.to_json(), JobRecoverReply
        listing = JobList(states=tuple(args.state) if args.state else None, agv=args.agv,
                          limit=args.limit)
        return jobs_list_key(site), listing.to_json(), JobListReply
    except (ValueError, ProtocolError) as exc:
        raise UserError(first_line(exc)) from None


def _site(args: argparse.Namespace) -> str:
    """The name of the site the SITE argument (else ``--site``) gives."""
    return site_name(args.site_arg if args.site_arg is not None else args.site)


def _describe(job: JobStatus) -> str:
    agv = f" on {job.assigned_agv}" if job.assigned_agv else ""
    why = f" ({job.failure_reason})" if job.failure_reason else ""
    due = f", due {iso_time(job.deadline)}" if job.deadline is not None else ""
    return (f"{job.id}  {job.state.value:<10} {job.pickup} -> {job.dropoff}  "
            f"{job.load.mass_kg:g} kg  priority {job.priority}{agv}{why}  "
            f"(released {iso_time(job.release_time)}{due}, {job.state.value.lower()} since "
            f"{iso_time(job.timestamps.get(job.state, job.updated_at))})")


def run(args: argparse.Namespace) -> int:
    """One query; prints the result, exit status 1 on a refusal or no answer."""
    selector, payload, model = _request(args)
    reply = ask_dispatcher(args, selector, payload, model, name="job",
                           connect_timeout_s=_CONNECT_S)
    if args.json:
        print(_iso_reply(reply))
    raise_refusal(reply.error)
    if args.json:
        return 0
    if isinstance(reply, JobSubmitReply):
        print(f"{reply.job_id}" + ("  (already submitted)" if reply.duplicate else ""))
    elif isinstance(reply, JobListReply):
        for job in reply.jobs:
            print(_describe(job))
        print(f"{len(reply.jobs)} of {reply.total} job(s)")
    else:
        assert reply.job is not None
        print(_describe(reply.job))
    return 0

