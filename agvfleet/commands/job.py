"""``agvfleet job submit|status|cancel|list|recover``: the job API of a running dispatcher,
over zenoh.

    agvfleet job submit --pickup roll-store --dropoff press-1-feed --mass 900
    agvfleet job status j-000001
    agvfleet job cancel j-000001 --reason "press down"
    agvfleet job list --state QUEUED --state ASSIGNED --json
    agvfleet job recover j-000001 delivered --by "Anna (shift lead)" --note "found on agv03"

Each is one zenoh query to ``fleet/{site}/jobs/...``. A refusal prints the dispatcher's
reason with its code (``unknown_station``, ``not_cancellable``...) and exits with status 1;
so does a dispatcher that does not answer, with what to check.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

from agvfleet.cli import UserError
from agvfleet.commands.options import add_connection_arguments
from fleet.jobs import JobState
from fleet.kinds import JobKind
from fleet.protocol import (
    ApiError,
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
    job_key,
    jobs_cancel_key,
    jobs_list_key,
    jobs_recover_key,
    jobs_submit_key,
)
from fleet.runtime.process import node_session
from fleet.transport import QueryError, query_json

__all__ = ["register", "run"]

# Bound of one query, s.
_TIMEOUT_S = 5.0


def register(sub: Any) -> None:
    """Add the ``job`` sub-command and its actions."""
    p = sub.add_parser("job",
                       description="Talk to the site's dispatcher through its job API.")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--site", default=os.environ.get("AGVFLEET_SITE", "printing-factory"),
                       help="the site's name (default: $AGVFLEET_SITE or printing-factory)")
        q.add_argument("--json", action="store_true", help="print the reply as JSON")
        add_connection_arguments(q)
        q.set_defaults(func=run)

    s = actions.add_parser("submit", help="submit a transport job")
    s.add_argument("--pickup", required=True, help="pickup station name")
    s.add_argument("--dropoff", required=True, help="drop-off station name")
    s.add_argument("--mass", type=float, default=500.0, metavar="KG",
                   help="the load's mass in kg (default 500)")
    s.add_argument("--load-type", default="pallet", help="the load's type (default pallet)")
    s.add_argument("--kind", choices=[k.value for k in JobKind], default=JobKind.GENERIC.value)
    s.add_argument("--priority", type=int, default=0, help="0 (routine) to 1000")
    s.add_argument("--client-id", default=None, help="idempotency key: resubmitting is safe")
    s.add_argument("--release", type=float, default=0.0, metavar="S",
                   help="release time, site seconds (default 0: now)")
    s.add_argument("--deadline", type=float, default=None, metavar="S",
                   help="deadline, site seconds")
    common(s)
    st = actions.add_parser("status", help="one job's state")
    st.add_argument("job_id")
    common(st)
    c = actions.add_parser("cancel", help="cancel a job not yet picked up")
    c.add_argument("job_id")
    c.add_argument("--reason", default=None)
    common(c)
    r = actions.add_parser(
        "recover", help="decide a job in RECOVERY: what was found of its load",
        description="Close a job in RECOVERY (its AGV was lost with the load perhaps on "
                    "board) as found: delivered -> DONE, returned (taken back by hand) -> "
                    "CANCELLED, lost -> FAILED. The decision is stored with --by; the AGV "
                    "that had the job takes jobs again only after it.")
    r.add_argument("job_id")
    r.add_argument("outcome", choices=["delivered", "returned", "lost"])
    r.add_argument("--by", required=True, help="who decides (stored with the transition)")
    r.add_argument("--note", default=None, help="what was found, where")
    common(r)
    ls = actions.add_parser("list", help="list jobs, oldest first")
    ls.add_argument("--state", action="append", choices=[j.value for j in JobState],
                    help="only jobs in this state (repeatable)")
    ls.add_argument("--agv", default=None, help="only jobs of this AGV")
    ls.add_argument("--limit", type=int, default=100, help="at most this many (1..1000)")
    common(ls)


def _request(args: argparse.Namespace) -> tuple[str, bytes | None, type[Any]]:
    """The selector, payload and reply model of the action; UserError for bad input."""
    site = args.site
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
        raise UserError(_first_line(exc)) from None


def _first_line(exc: Exception) -> str:
    errors = getattr(exc, "errors", None)
    if callable(errors):
        try:
            first = errors(include_url=False)[0]
            where = ".".join(str(p) for p in first["loc"]) or "request"
            return f"{where}: {first['msg']}"
        except (TypeError, IndexError, KeyError):
            pass
    return str(exc).splitlines()[0]


def _describe(job: JobStatus) -> str:
    agv = f" on {job.assigned_agv}" if job.assigned_agv else ""
    why = f" ({job.failure_reason})" if job.failure_reason else ""
    return (f"{job.id}  {job.state.value:<10} {job.pickup} -> {job.dropoff}  "
            f"{job.load.mass_kg:g} kg{agv}{why}")


def run(args: argparse.Namespace) -> int:
    """One query; prints the result, exit status 1 on a refusal or no answer."""
    selector, payload, model = _request(args)
    with node_session(connect=args.connect, config_file=args.config, name="job",
                      allow_remote=args.allow_remote) as session:
        try:
            reply = query_json(session, selector, model, request=payload, timeout_s=_TIMEOUT_S,
                               service="the dispatcher")
        except QueryError as exc:
            raise UserError(str(exc)) from None
    if args.json:
        print(reply.to_json().decode())
    error: ApiError | None = reply.error
    if error is not None:
        field = f" [{error.field}]" if error.field else ""
        raise UserError(f"refused ({error.code.value}){field}: {error.message}")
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

