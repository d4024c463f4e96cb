"""The HTTP API and the web console of one site: a FastAPI application.

Every request is answered from what the dispatcher tells over zenoh (a
:class:`~fleet.api.link.DispatcherLink`), or from the :class:`~fleet.api.link.EventHub`'s
latest AGV list, never from a store of its own: the API process holds no state that could
disagree with the dispatcher's. Routes, under ``/api/v1``:

=========================================  ========  ====================================
route                                      role      what
=========================================  ========  ====================================
``GET  /site``, ``GET /site/map.png``      viewer    map metadata and image, stations, zones
``GET  /jobs``                             viewer    list (state, station, agv, since, limit)
``POST /jobs``                             operator  submit (``Idempotency-Key`` header)
``GET  /jobs/{id}``                        viewer    one job
``POST /jobs/{id}/cancel``                 operator  cancel a job not yet picked up
``POST /jobs/{id}/recover``                operator  decide a job in RECOVERY: delivered,
                                                     returned or lost
``GET  /agvs``, ``GET /agvs/{serial}``     viewer    every AGV, one AGV
``GET  /paths``                            viewer    each AGV's order path: base, horizon
``POST /agvs/{serial}/{command}``          operator  pause, resume, out-of-service,
                                                     in-service, charge
``GET  /kpis``                             viewer    the running shift's figures
``GET  /events``                           viewer    server-sent events: job, agvs, path,
                                                     alert
``GET  /whoami``                           viewer    the token's name and role
``POST /admin/tokens/reload``              admin     read the token file again
=========================================  ========  ====================================

``/`` is the web console (static files shipped in the package), ``/openapi.json`` the
OpenAPI document, ``/healthz`` a liveness probe; these three need no token.

Errors are ``application/problem+json`` (:class:`~fleet.api.models.Problem`) with a stable
``code``: the dispatcher's (``unknown_station``, ``not_cancellable``, ``not_in_recovery``,
``unknown_agv``, ``command_refused``...) and the API's own (``unauthorized`` 401, ``forbidden`` 403,
``not_found`` 404, ``invalid_message`` 422, ``payload_too_large`` 413, ``busy`` and
``dispatcher_unavailable`` 503). A refused request changes nothing.
"""

from __future__ import annotations

import asyncio
import io
import json
import logging
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum
from importlib import resources
from typing import Annotated, Any

import numpy as np
from fastapi import Depends, FastAPI, Header, Path, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response, StreamingResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from PIL import Image
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from fleet.api.auth import Role, TokenFileError, TokenHolder, Tokens, load_tokens
from fleet.api.link import BusyError, DispatcherLink, EventHub, UnavailableError
from fleet.api.models import (
    AgvCommandBody,
    AgvCommandOut,
    AgvOut,
    JobIn,
    JobOut,
    JobPage,
    JobRecoverIn,
    JobSubmitted,
    Kpis,
    PathOut,
    Problem,
    SiteOut,
    agv_out,
    iso,
    job_out,
    site_out,
    site_seconds,
)
from fleet.jobs import JobState
from fleet.protocol import (
    MAX_LIST_LIMIT,
    ApiError,
    JobCancel,
    JobCancelReply,
    JobList,
    JobListReply,
    JobRecover,
    JobRecoverReply,
    JobStatusReply,
    JobSubmit,
    JobSubmitReply,
    job_key,
    jobs_cancel_key,
    jobs_list_key,
    jobs_recover_key,
    jobs_submit_key,
)
from fleet.protocol.agvs_api import (
    AgvCommand,
    AgvCommandKind,
    AgvCommandReply,
    AgvStatus,
)
from fleet.protocol.topics import RESERVED_JOB_WORDS, agvs_command_key
from fleet.protocol.wire import describe_validation_error
from fleet.runtime.simwire import DispatcherReport, DispatcherReportRequest, report_key
from fleet.site import Site

__all__ = ["API_PREFIX", "ApiProblemError", "ApiSettings", "build_app"]

log = logging.getLogger("fleet.api")

API_PREFIX = "/api/v1"
PROBLEM_JSON = "application/problem+json"

# The dispatcher's stable codes and the HTTP status each is answered with.
_STATUS_OF = {
    "invalid_job": 422, "unknown_station": 422, "unreachable_station": 422,
    "no_capable_agv": 422, "client_id_conflict": 409, "unknown_job": 404,
    "not_cancellable": 409, "not_in_recovery": 409, "invalid_message": 422,
    "illegal_transition": 409, "internal_error": 500, "unknown_agv": 404, "command_refused": 409,
}
_TITLES = {400: "Bad Request", 401: "Unauthorized", 403: "Forbidden", 404: "Not Found",
           405: "Method Not Allowed", 409: "Conflict", 413: "Content Too Large",
           422: "Unprocessable Content", 500: "Internal Server Error",
           503: "Service UnavailableError"}


class ApiProblemError(Exception):
    """A request refused: HTTP status, stable code, what was wrong, the field at fault."""

    def __init__(self, status: int, code: str, detail: str, field: str | None = None,
                 headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.status, self.code, self.detail, self.field = status, code, detail, field
        self.headers = headers or {}

    @classmethod
    def of(cls, error: ApiError) -> ApiProblemError:
        """The problem for the dispatcher's error reply."""
        code = error.code.value
        return cls(_STATUS_OF.get(code, 500), code, error.message, error.field)

    def response(self) -> JSONResponse:
        body = Problem(type=f"urn:agvfleet:problem:{self.code}",
                       title=_TITLES.get(self.status, "Error"), status=self.status,
                       detail=self.detail, code=self.code, field=self.field)
        return JSONResponse(body.model_dump(), status_code=self.status,
                            media_type=PROBLEM_JSON, headers=self.headers)


@dataclass
class ApiSettings:
    """tokens_file: where the tokens came from (reloaded from there). max_body_bytes: the
    largest request body taken. max_in_flight: see DispatcherLink."""

    tokens_file: str | None = None
    max_body_bytes: int = 64 * 1024


class AgvAction(StrEnum):
    """The AGV commands as the URL writes them."""

    PAUSE = "pause"
    RESUME = "resume"
    OUT_OF_SERVICE = "out-of-service"
    IN_SERVICE = "in-service"
    CHARGE = "charge"


_COMMAND_OF = {
    AgvAction.PAUSE: AgvCommandKind.PAUSE, AgvAction.RESUME: AgvCommandKind.RESUME,
    AgvAction.OUT_OF_SERVICE: AgvCommandKind.OUT_OF_SERVICE,
    AgvAction.IN_SERVICE: AgvCommandKind.IN_SERVICE, AgvAction.CHARGE: AgvCommandKind.CHARGE,
}

# Events sent to one client in one write at most.
_EVENTS_PER_WRITE = 64

_PROBLEMS: dict[int | str, dict[str, Any]] = {
    status: {"model": Problem, "content": {PROBLEM_JSON: {}}, "description": _TITLES[status]}
    for status in (401, 403, 404, 409, 413, 422, 503)}


# ----------------------------------------------------------------- body size limit
Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


class BodyLimit:
    """ASGI middleware: a request body over ``limit`` bytes is answered 413 before the
    application sees any of it (the body is read into memory up to the limit, then
    handed on)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.limit:
            await self._refuse(scope, send)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._refuse(scope, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, send: Send) -> None:
        response = ApiProblemError(413, "payload_too_large",
                              f"the request body is over {self.limit} bytes").response()
        await response(scope, self._no_receive, send)

    @staticmethod
    async def _no_receive() -> Message:
        return {"type": "http.disconnect"}


# ------------------------------------------------------------------------ auth
# The checks are coroutines (they never block): run on the event loop, not handed to a
# worker thread and back for every request.
_bearer = HTTPBearer(auto_error=False, description="a token of the API's token file")


def _holder(request: Request, credentials: HTTPAuthorizationCredentials | None,
            role: Role) -> TokenHolder:
    """The token's holder, if it may do what ``role`` may; 401 or 403 otherwise."""
    header = None if credentials is None else f"Bearer {credentials.credentials}"
    tokens: Tokens = request.app.state.tokens
    holder = tokens.holder(header)
    if holder is None:
        raise ApiProblemError(401, "unauthorized",
                              "a valid bearer token is needed (Authorization: Bearer ...)",
                              headers={"WWW-Authenticate": "Bearer"})
    if not holder.may(role):
        raise ApiProblemError(403, "forbidden", f"{holder.name} is a {holder.role.label}; "
                              f"this needs the {role.label} role")
    return holder


async def _viewer(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> TokenHolder:
    return _holder(request, credentials, Role.VIEWER)


async def _operator(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> TokenHolder:
    return _holder(request, credentials, Role.OPERATOR)


async def _admin(request: Request, credentials: Annotated[
        HTTPAuthorizationCredentials | None, Depends(_bearer)]) -> TokenHolder:
    return _holder(request, credentials, Role.ADMIN)


ViewerDep = Annotated[TokenHolder, Depends(_viewer)]
OperatorDep = Annotated[TokenHolder, Depends(_operator)]
AdminDep = Annotated[TokenHolder, Depends(_admin)]
JobIdPath = Annotated[str, Path(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$")]
SerialPath = Annotated[str, Path(min_length=1, max_length=128)]


# --------------------------------------------------------------------- the app
def _paused(agv: AgvStatus) -> bool:
    """Whether the AGV is paused as it reports it (as asked, if it reports nothing)."""
    return agv.paused if agv.reported_paused is None else agv.reported_paused


def _map_png(site: Site) -> bytes:
    """The site's map as a PNG: one pixel a cell, blocked cells dark, top row highest y."""
    blocked = np.flipud(site.grid.blocked)
    pixels = np.where(blocked, 60, 245).astype(np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels, mode="L").save(out, format="PNG")
    return out.getvalue()


def _field_of(loc: tuple[int | str, ...]) -> str:
    """The field a validation error's location names: the parameter's name for a query,
    path or header parameter (not which of a repeated one), the dotted path in a body."""
    if len(loc) >= 2 and loc[0] in ("query", "path", "header"):
        return str(loc[1])
    return ".".join(str(p) for p in loc if p != "body")


def build_app(site: Site, link: DispatcherLink, hub: EventHub, tokens: Tokens, *,
              settings: ApiSettings | None = None) -> FastAPI:
    """The application of one site (see the module docstring)."""
    config = settings or ApiSettings()
    map_png = _map_png(site)
    site_body = site_out(site, map_image=f"{API_PREFIX}/site/map.png")
    name = site.name
    station_names = frozenset(s.name for s in site.stations)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        hub.start(asyncio.get_running_loop())
        try:
            yield
        finally:
            hub.stop()

    app = FastAPI(
        title="agvfleet", version="1",
        summary="Transport jobs, AGVs and the live fleet of one site",
        description=("The HTTP API of an agvfleet site. Every route under /api/v1 needs a "
                     "bearer token (roles viewer, operator, admin). Times are ISO 8601 "
                     "UTC; priority is 0 (routine) to 10 (most urgent); errors are "
                     "application/problem+json with a stable code."),
        docs_url=None, redoc_url=None, lifespan=lifespan)
    app.state.tokens = tokens

    # ------------------------------------------------------------- errors
    @app.exception_handler(ApiProblemError)
    async def _problem(request: Request, exc: ApiProblemError) -> JSONResponse:
        return exc.response()

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first = errors[0] if errors else {"loc": (), "msg": "invalid request"}
        field = _field_of(tuple(first.get("loc", ())))
        if first.get("type") == "json_invalid":
            detail = "the body is not valid JSON"
        else:
            detail = f"{field or 'request'}: {first.get('msg', 'invalid')}"
        return ApiProblemError(422, "invalid_message", detail, field or None).response()

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
        return ApiProblemError(exc.status_code, code, str(exc.detail)).response()

    def ask(selector: str, model: type[Any], request: Any = None) -> Any:
        try:
            reply = link.query(selector, model, request)
        except BusyError:
            raise ApiProblemError(503, "busy", "too many requests in flight; retry shortly",
                             headers={"Retry-After": "1"}) from None
        except UnavailableError as exc:
            raise ApiProblemError(503, "dispatcher_unavailable", str(exc).splitlines()[0],
                             headers={"Retry-After": "5"}) from None
        if getattr(reply, "error", None) is not None:
            raise ApiProblemError.of(reply.error)
        return reply

    def now() -> float:
        return hub.t

    # -------------------------------------------------------------- routes
    @app.get("/healthz", include_in_schema=False)
    def healthz() -> dict[str, Any]:
        return {"ok": True, "site": name, "dispatcher_heard": hub.polled.is_set()}

    @app.get(f"{API_PREFIX}/whoami", tags=["access"], responses=_PROBLEMS)
    def whoami(holder: ViewerDep) -> dict[str, str]:
        """The token's holder and role."""
        return {"name": holder.name, "role": holder.role.label}

    @app.post(f"{API_PREFIX}/admin/tokens/reload", tags=["access"], responses=_PROBLEMS)
    def reload_tokens(holder: AdminDep) -> dict[str, int]:
        """Read the token file again (a bad file is refused and the old tokens stay)."""
        if config.tokens_file is None:
            raise ApiProblemError(409, "no_token_file", "the tokens were not read from a file")
        try:
            app.state.tokens = load_tokens(config.tokens_file)
        except TokenFileError as exc:
            raise ApiProblemError(422, "invalid_token_file", str(exc)) from None
        log.info("api: token file reloaded by %s: %d tokens", holder.name,
                 len(app.state.tokens))
        return {"tokens": len(app.state.tokens)}

    @app.get(f"{API_PREFIX}/site", tags=["site"], responses=_PROBLEMS)
    def get_site(holder: ViewerDep) -> SiteOut:
        """The map's metadata, the stations and the zones."""
        return site_body

    @app.get(f"{API_PREFIX}/site/map.png", tags=["site"], responses=_PROBLEMS,
             response_class=Response)
    def get_map(holder: ViewerDep) -> Response:
        """The map as a PNG image: one pixel a cell, top row the highest y."""
        return Response(map_png, media_type="image/png",
                        headers={"Cache-Control": "max-age=3600"})

    @app.get(f"{API_PREFIX}/jobs", tags=["jobs"], responses=_PROBLEMS)
    def list_jobs(holder: ViewerDep,
                  state_: Annotated[list[JobState] | None, Query(alias="state")] = None,
                  station: Annotated[str | None, Query(min_length=1, max_length=128)] = None,
                  agv: Annotated[str | None, Query(min_length=1, max_length=128)] = None,
                  since: datetime | None = None,
                  limit: Annotated[int, Query(ge=1, le=MAX_LIST_LIMIT)] = 100) -> JobPage:
        """Jobs oldest first: in these states (repeatable), at this station (pickup or
        drop-off), of this AGV, created since this time."""
        request = JobList(states=tuple(state_) if state_ else None, agv=agv, station=station,
                          since=None if since is None else site_seconds(since), limit=limit)
        reply: JobListReply = ask(jobs_list_key(name), JobListReply, request)
        t = now()
        return JobPage(jobs=[job_out(j, now=t) for j in reply.jobs], total=reply.total)

    @app.post(f"{API_PREFIX}/jobs", tags=["jobs"], status_code=201, responses={
        **_PROBLEMS, 200: {"model": JobSubmitted, "description": "submitted before"}})
    def submit_job(body: JobIn, holder: OperatorDep, response: Response,
                   idempotency_key: Annotated[str | None, Header(
                       min_length=1, max_length=128)] = None) -> JobSubmitted:
        """Submit a transport job. The same ``client_id`` (or ``Idempotency-Key``) again
        answers 200 with the job stored the first time."""
        for where, station in (("pickup", body.pickup), ("dropoff", body.dropoff)):
            if station not in station_names:
                raise ApiProblemError(422, "unknown_station", f"{where} station {station!r} "
                                      f"is not on site {name!r}", where)
        client_id = body.client_id
        if idempotency_key is not None:
            if client_id is not None and client_id != idempotency_key:
                raise ApiProblemError(422, "invalid_message", "client_id and the Idempotency-Key "
                                 "header differ", "client_id")
            client_id = idempotency_key
        try:
            request = JobSubmit.model_validate({
                "client_id": client_id, "kind": body.kind, "pickup": body.pickup,
                "dropoff": body.dropoff, "priority": body.priority,
                "release_time": 0.0 if body.release_time is None
                else site_seconds(body.release_time),
                "deadline": None if body.deadline is None else site_seconds(body.deadline),
                "load": {"mass_kg": body.load.mass_kg, "type": body.load.type}})
        except ValidationError as exc:
            where, why = (describe_validation_error(exc) or [("", "invalid job")])[0]
            raise ApiProblemError(422, "invalid_job", why, where or None) from None
        reply: JobSubmitReply = ask(jobs_submit_key(name), JobSubmitReply, request)
        assert reply.job_id is not None
        href = f"{API_PREFIX}/jobs/{reply.job_id}"
        response.headers["Location"] = href
        if reply.duplicate:
            response.status_code = 200
        return JobSubmitted(id=reply.job_id, duplicate=reply.duplicate, href=href)

    @app.get(f"{API_PREFIX}/jobs/{{job_id}}", tags=["jobs"], responses=_PROBLEMS)
    async def get_job(job_id: JobIdPath, holder: ViewerDep) -> JobOut:
        """One job: as its latest transition published told it (a few ms behind the
        dispatcher; at most 10 s, should a publication be lost), else as the dispatcher
        answers."""
        if job_id in RESERVED_JOB_WORDS:
            raise ApiProblemError(404, "unknown_job", f"no job {job_id!r}", "job_id")
        job = hub.job(job_id)
        if job is None:
            # the query blocks: on a worker thread, not on the event loop
            reply: JobStatusReply = await run_in_threadpool(
                ask, job_key(name, job_id), JobStatusReply)
            assert reply.job is not None
            job = reply.job
            hub.remember_job(job)
        return job_out(job, now=now())

    @app.post(f"{API_PREFIX}/jobs/{{job_id}}/cancel", tags=["jobs"], responses=_PROBLEMS)
    def cancel_job(job_id: JobIdPath, holder: OperatorDep,
                   body: AgvCommandBody | None = None) -> JobOut:
        """Cancel a job whose load is not on board yet."""
        reason = body.reason if body is not None and body.reason else f"by {holder.name}"
        reply: JobCancelReply = ask(jobs_cancel_key(name), JobCancelReply,
                                    JobCancel(job_id=job_id, reason=reason))
        assert reply.job is not None
        hub.remember_job(reply.job)
        return job_out(reply.job, now=now())

    @app.post(f"{API_PREFIX}/jobs/{{job_id}}/recover", tags=["jobs"], responses=_PROBLEMS)
    def recover_job(job_id: JobIdPath, body: JobRecoverIn, holder: OperatorDep) -> JobOut:
        """The operator's way out of RECOVERY: what was found of the job's load decides its
        end (``delivered`` DONE, ``returned`` CANCELLED, ``lost`` FAILED); the decision is
        recorded with the token's name and the note. A job in another state is refused
        (409 ``not_in_recovery``) and changes nothing."""
        try:
            request = JobRecover(job_id=job_id, outcome=body.outcome, by=holder.name,
                                 note=body.note or None)
        except ValidationError as exc:
            where, why = (describe_validation_error(exc) or [("", "invalid decision")])[0]
            raise ApiProblemError(422, "invalid_message", why, where or None) from None
        reply: JobRecoverReply = ask(jobs_recover_key(name), JobRecoverReply, request)
        assert reply.job is not None
        hub.remember_job(reply.job)
        log.info("api: %s %s by %s", job_id, body.outcome, holder.name)
        return job_out(reply.job, now=now())

    async def _fresh() -> None:
        """An AGV list there is (asked for on a worker thread if none came yet)."""
        if not hub.polled.is_set():
            await run_in_threadpool(_first_list)

    def _first_list() -> None:
        if not hub.polled.is_set():
            try:
                hub.refresh()
            except BusyError:
                raise ApiProblemError(503, "busy", "too many requests in flight; retry shortly",
                                 headers={"Retry-After": "1"}) from None
            except UnavailableError as exc:
                raise ApiProblemError(503, "dispatcher_unavailable", str(exc).splitlines()[0],
                                 headers={"Retry-After": "5"}) from None

    @app.get(f"{API_PREFIX}/agvs", tags=["agvs"], response_model=list[AgvOut],
             responses=_PROBLEMS)
    async def list_agvs(holder: ViewerDep) -> Response:
        """Every AGV, in site order (as of the latest AGV list, at most a poll period
        old)."""
        await _fresh()
        return Response(hub.agvs_json(), media_type="application/json")

    @app.get(f"{API_PREFIX}/agvs/{{serial}}", tags=["agvs"], responses=_PROBLEMS)
    async def get_agv(serial: SerialPath, holder: ViewerDep) -> AgvOut:
        """One AGV."""
        await _fresh()
        status = hub.agv(serial)
        if status is None:
            raise ApiProblemError(404, "unknown_agv", f"no AGV {serial!r} in this fleet", "serial")
        return agv_out(status)

    @app.post(f"{API_PREFIX}/agvs/{{serial}}/{{command}}", tags=["agvs"], responses=_PROBLEMS)
    def command_agv(serial: SerialPath, command: AgvAction, holder: OperatorDep,
                    body: AgvCommandBody | None = None) -> AgvCommandOut:
        """Pause, resume, take out of service, put back in service, or send to charge; the
        command is recorded with the token's name."""
        request = AgvCommand(agv=serial, command=_COMMAND_OF[command], by=holder.name,
                             reason=None if body is None else body.reason)
        reply: AgvCommandReply = ask(agvs_command_key(name), AgvCommandReply, request)
        assert reply.agv is not None
        hub.update_agv(reply.agv)
        log.info("api: %s %s by %s", serial, command.value, holder.name)
        return AgvCommandOut(agv=agv_out(reply.agv))

    @app.get(f"{API_PREFIX}/paths", tags=["agvs"], response_model=list[PathOut],
             responses=_PROBLEMS)
    def list_paths(holder: ViewerDep) -> list[dict[str, Any]]:
        """Each AGV's current order path as the dispatcher sent it: the base (released
        nodes) and the horizon (the nodes not released yet, from the base's last one), as
        [x, y] points (m). An AGV whose order is done keeps its last path until the next
        order; its ``order_id`` then differs from the AGV's, or it is ``idle``."""
        return hub.paths()

    @app.get(f"{API_PREFIX}/kpis", tags=["fleet"], responses=_PROBLEMS)
    def kpis(holder: ViewerDep,
             since: Annotated[datetime | None, Query(
                 description="start of the shift (default: the API's start)")] = None
             ) -> Kpis:
        """The running shift's jobs and the fleet now."""
        _first_list()
        t, agvs = hub.agvs()
        start = hub.first_t if since is None else site_seconds(since)
        listing: JobListReply = ask(jobs_list_key(name), JobListReply,
                                    JobList(since=start, limit=MAX_LIST_LIMIT))
        report: DispatcherReport = ask(report_key(name), DispatcherReport,
                                       DispatcherReportRequest(limit=1))
        jobs = listing.jobs
        done = [j for j in jobs if j.state is JobState.DONE]
        views = [job_out(j, now=t) for j in jobs]
        late = sum(v.late for v in views)
        on_time = [j.timestamps[JobState.DONE] <= j.deadline for j in done
                   if j.deadline is not None]
        on_time_ok = sum(on_time)
        leads = [j.timestamps[JobState.DONE] - j.created_at for j in done]
        online = [a for a in agvs if a.connection == "online"]
        return Kpis(
            at=iso(t), since=iso(start), jobs_submitted=listing.total, jobs_done=len(done),
            jobs_open=sum(j.is_open for j in jobs),
            jobs_failed=sum(j.state is JobState.FAILED for j in jobs),
            jobs_cancelled=sum(j.state is JobState.CANCELLED for j in jobs),
            jobs_late=late,
            on_time_percent=round(100.0 * on_time_ok / len(on_time), 1) if on_time else None,
            mean_lead_time_s=round(sum(leads) / len(leads), 1) if leads else None,
            agvs=len(agvs), agvs_online=len(online),
            agvs_working=sum(a.mode == "job" for a in online),
            agvs_driving=sum(a.driving and not _paused(a) for a in online),
            agvs_paused=sum(_paused(a) for a in agvs),
            agvs_out_of_service=sum(a.out_of_service for a in agvs),
            agvs_lost=sum(a.connection == "lost" for a in agvs),
            mean_battery_percent=round(sum(a.battery_percent for a in online) / len(online), 1)
            if online else None,
            counters=report.counters)

    @app.get(f"{API_PREFIX}/events", tags=["fleet"], responses={
        **_PROBLEMS, 200: {"content": {"text/event-stream": {}},
                           "description": "server-sent events: job, agvs, path, alert, "
                                          "dropped"}},
             response_class=StreamingResponse)
    async def events(holder: ViewerDep) -> StreamingResponse:
        """Server-sent events: ``agvs`` (every AGV first, then those that changed, at most
        once a poll period), ``job`` (each transition), ``path`` (an AGV's order path, as
        ``GET /paths`` gives it: each one first, then each order or order update sent),
        ``alert`` (an AGV lost, stuck or in error; a job to RECOVERY or FAILED) and
        ``dropped`` (events lost by a client too slow to read them)."""
        client = hub.subscribe()
        if client is None:
            raise ApiProblemError(503, "busy", "too many event-stream clients",
                             headers={"Retry-After": "5"})

        async def stream() -> AsyncIterator[bytes]:
            try:
                yield b"retry: 2000\n\n" + hub.snapshot()
                told = 0
                queue = client.queue
                while True:
                    try:
                        event = await asyncio.wait_for(queue.get(), timeout=15.0)
                    except TimeoutError:
                        yield b": keep-alive\n\n"
                        continue
                    # what else is queued goes in the same write: one wake-up and one send
                    # per client for a burst of events, not one per event
                    chunks = [event.sse]
                    while len(chunks) < _EVENTS_PER_WRITE and not queue.empty():
                        chunks.append(queue.get_nowait().sse)
                    if client.dropped > told:
                        lost, told = client.dropped - told, client.dropped
                        chunks.insert(0, f"event: dropped\ndata: {json.dumps({'events': lost})}"
                                      "\n\n".encode())
                    yield b"".join(chunks)
            finally:
                hub.unsubscribe(client)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store",
                                          "X-Accel-Buffering": "no"})

    # ------------------------------------------------------------ console
    static = resources.files("fleet.api").joinpath("static")
    kinds = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
             ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml"}

    @app.get("/", include_in_schema=False)
    def console() -> Response:
        return Response(static.joinpath("index.html").read_bytes(), media_type=kinds[".html"])

    @app.get("/console/{asset}", include_in_schema=False)
    def console_asset(asset: str) -> Response:
        suffix = asset[asset.rfind("."):] if "." in asset else ""
        target = static.joinpath(asset)
        if "/" in asset or suffix not in kinds or not target.is_file():
            raise ApiProblemError(404, "not_found", f"no console file {asset!r}")
        return Response(target.read_bytes(), media_type=kinds[suffix],
                        headers={"Cache-Control": "no-cache"})

    app.add_middleware(BodyLimit, limit=config.max_body_bytes)
    return app
