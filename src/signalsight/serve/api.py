"""The service's HTTP API and dashboard (FastAPI): reads for anyone on loopback (and with a token
beyond it), writes with a bearer token, each write checked, rate-limited and logged.

Under ``/api/v1/``: ``state``, ``counts``, ``events``, ``plans``, ``runs``, ``timeline``,
``spat`` (SAE J2735 states and change windows per signal group), ``nema`` (the NEMA phase map),
``events.csv?format=indiana`` (the hi-res log), ``cameras``, ``cameras/{name}.jpg``, ``stream``
(server-sent events) to read; ``plan``,
``controller``, ``fallback``, ``ack`` to write. The OpenAPI spec is at ``/openapi.json``, its
pages at ``/docs``, the dashboard at ``/``.

Auth: a write needs ``Authorization: Bearer <write token>``: no or an unknown token is 401, a
read-only token is 403. Writes are enabled only when a write token was given (environment or
token file, never the command line). A burst of writes past the bucket is 429 with
``Retry-After``. Where the service listens beyond loopback, reads need a read or write token too
(the header, or the dashboard's cookie), unless ``serve --public-read``. An address whose tokens
failed :data:`FAILED_AUTH_BURST` times is answered 429 before its next token is looked at. A
request body over :data:`MAX_BODY` bytes is 413.
"""

import asyncio
import datetime as dt
import hmac
import json
import math
import re
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any
from urllib.parse import unquote

from fastapi import Depends, FastAPI, Header, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

from signalsight import __version__
from signalsight.serve.engine import ControlLost, LiveJunction, Refused
from signalsight.serve.store import HIRES_MAX

if TYPE_CHECKING:
    from signalsight.serve.process import ControlProcess

__all__ = ["MAX_BODY", "RateLimit", "Tokens", "create_app"]

MAX_BODY = 16 * 1024
FAILED_AUTH_BURST = 5  # failed tokens an address may try at once
FAILED_AUTH_PER_S = 0.1  # then one each 10 s
TOKEN_COOKIE = "signalsight_token"  # the dashboard's token (EventSource sends no headers)
STATIC = Path(__file__).parent / "static"
_BEARER = "Bearer "
_EVENT_ID = re.compile(r"[0-9]{1,18}")
HIRES_FORMATS = ("indiana",)  # the Indiana hi-res enumerations' columns, as atspm reads them


@dataclass(frozen=True)
class Tokens:
    """Who may write: write tokens; read-only tokens (a write with one is 403).

    Attributes:
        names: token -> the name events and plans record for it (never the token).
        reads_need_token: every read needs a read or write token too (``serve`` bound to an
            address other than loopback, without ``--public-read``).
    """

    write: frozenset[str] = frozenset()
    read: frozenset[str] = frozenset()
    names: Mapping[str, str] = field(default_factory=dict)
    reads_need_token: bool = False

    @property
    def writes_enabled(self) -> bool:
        return bool(self.write)

    def role(self, token: str) -> str | None:
        """``write``, ``read`` or ``None``; compared as bytes in constant time, so a token of
        any characters is an unknown token, never an error."""
        given = token.encode("utf-8", "surrogateescape")
        for role, tokens in (("write", self.write), ("read", self.read)):
            if any(hmac.compare_digest(given, t.encode("utf-8")) for t in tokens):
                return role
        return None

    def name(self, token: str) -> str:
        """The operator a known token names (its role when the token file gave no name)."""
        for t, name in self.names.items():
            if hmac.compare_digest(token.encode("utf-8", "surrogateescape"), t.encode("utf-8")):
                return name
        return f"{self.role(token) or 'unknown'} token"


@dataclass
class RateLimit:
    """A token bucket per caller: ``burst`` writes at once, then ``per_s`` a second.

    >>> r = RateLimit(burst=2, per_s=1.0, clock=lambda: 0.0)
    >>> [r.take("a") for _ in range(3)]
    [0.0, 0.0, 1.0]
    """

    burst: int = 5
    per_s: float = 1.0
    clock: Any = time.monotonic
    _buckets: dict[str, tuple[float, float]] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def take(self, who: str) -> float:
        """0 when ``who`` may write now (and takes a token), else the seconds to wait."""
        with self._lock:
            now = self.clock()
            level, last = self._buckets.get(who, (float(self.burst), now))
            level = min(float(self.burst), level + (now - last) * self.per_s)
            if level >= 1.0:
                self._buckets[who] = (level - 1.0, now)
                return 0.0
            self._buckets[who] = (level, now)
            return (1.0 - level) / self.per_s

    def wait(self, who: str) -> float:
        """The seconds until ``who`` has a token again (0: now), taking none.

        >>> r = RateLimit(burst=1, per_s=0.5, clock=lambda: 0.0)
        >>> r.wait("a"), r.take("a"), r.wait("a")
        (0.0, 0.0, 2.0)
        """
        with self._lock:
            now = self.clock()
            level, last = self._buckets.get(who, (float(self.burst), now))
            level = min(float(self.burst), level + (now - last) * self.per_s)
            return 0.0 if level >= 1.0 else (1.0 - level) / self.per_s


class PlanBody(BaseModel):
    """A fixed plan held until changed: one green per stage, in stage order."""

    model_config = ConfigDict(extra="forbid")
    greens_s: list[float] = Field(min_length=1, max_length=16, description="seconds per stage")


class ControllerBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=64, description="a controller of the registry")
    options: dict[str, float | int | str | bool] = Field(default_factory=dict, max_length=32)


class FallbackBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reason: str = Field(default="operator request", min_length=1, max_length=200)


class AckBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    event_seq: int = Field(ge=1, le=2**62, description="the event acknowledged")
    note: str = Field(default="", max_length=500)


class Accepted(BaseModel):
    accepted: bool
    model_config = ConfigDict(extra="allow")


class _BodyLimit:
    """Refuses request bodies over ``limit`` bytes (413) before they are read whole."""

    def __init__(self, app: Any, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        too_big = False
        if length is not None:
            try:
                too_big = int(length) > self.limit
            except ValueError:
                too_big = True
        if too_big:
            await _send_json(send, 413, {"detail": f"request body over {self.limit} bytes"})
            return
        if length is None and scope.get("method") in ("POST", "PUT", "PATCH"):
            # no length given (chunked): read the body here, up to the limit, then replay it
            chunks, seen, more = [], 0, True
            while more:
                message = await receive()
                if message["type"] != "http.request":
                    return
                chunks.append(message.get("body", b""))
                seen += len(chunks[-1])
                more = message.get("more_body", False)
                if seen > self.limit:
                    await _send_json(send, 413, {"detail": f"request body over {self.limit} bytes"})
                    return
            body = b"".join(chunks)
            sent = False

            async def replay() -> Any:
                nonlocal sent
                if not sent:
                    sent = True
                    return {"type": "http.request", "body": body, "more_body": False}
                return await receive()

            await self.app(scope, replay, send)
            return
        await self.app(scope, receive, send)


async def _send_json(send: Any, status: int, body: dict[str, Any]) -> None:
    data = json.dumps(body).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(data)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": data})


def create_app(
    engine: "LiveJunction | ControlProcess",
    *,
    tokens: Tokens | None = None,
    rate: RateLimit | None = None,
    fail_limit: RateLimit | None = None,
) -> FastAPI:
    """The API and dashboard of ``engine``. ``rate``: writes per token; ``fail_limit``: failed
    authentications per client address (default: 5 at once, then one each 10 s)."""
    tokens = tokens or Tokens()
    rate = rate or RateLimit()
    fails = fail_limit or RateLimit(burst=FAILED_AUTH_BURST, per_s=FAILED_AUTH_PER_S)
    app = FastAPI(
        title="signalsight live",
        version=__version__,
        description="Cameras in, timing plans out: the live state, history and operator "
        "actions of one signalised junction.",
    )
    jpeg_cache: dict[str, tuple[int, bytes]] = {}

    def identify(
        request: Request, authorization: str | None, *, cookie: bool = True
    ) -> tuple[str, str]:
        """The role and token of the caller; 401 without a known token, 429 for an address that
        failed too often (checked first: guessing costs time). ``cookie``: the dashboard's
        cookie counts too (reads only: a write needs the header, so no other site's page can
        make a browser write)."""
        where = request.client.host if request.client else "unknown"
        wait = fails.wait(where)
        if wait > 0:
            raise HTTPException(
                429,
                f"too many failed tokens from this address: retry in {wait:.0f} s",
                headers={"Retry-After": str(max(1, math.ceil(wait)))},
            )
        token = None
        if authorization and authorization.startswith(_BEARER):
            token = authorization[len(_BEARER) :].strip()
        elif cookie and request.cookies.get(TOKEN_COOKIE):  # the dashboard's token prompt
            token = unquote(request.cookies[TOKEN_COOKIE])
        role = None if not token else tokens.role(token)
        if token is None or role is None:
            fails.take(where)
            raise HTTPException(
                401,
                "expected 'Authorization: Bearer <token>'" if token is None else "unknown token",
                headers={"WWW-Authenticate": "Bearer"},
            )
        return role, token

    def reader(request: Request, authorization: Annotated[str | None, Header()] = None) -> None:
        """Reads need a read or write token where the service is not on loopback only."""
        if tokens.reads_need_token:
            identify(request, authorization)

    def read_get(path: str, **kw: Any) -> Any:
        kw["dependencies"] = [*kw.get("dependencies", ()), Depends(reader)]
        if tokens.reads_need_token:
            kw["responses"] = {401: {}, 429: {}, **kw.get("responses", {})}
        return app.get(path, **kw)

    def writer(request: Request, authorization: Annotated[str | None, Header()] = None) -> str:
        """The caller of a write (the name of its token): its token's role must be ``write``."""
        if not tokens.writes_enabled:
            raise HTTPException(
                403, "writes are disabled: start serve with SIGNALSIGHT_TOKEN or --token-file"
            )
        role, token = identify(request, authorization, cookie=False)
        if role != "write":
            raise HTTPException(403, "this token may only read")
        wait = rate.take(token)
        if wait > 0:
            raise HTTPException(
                429,
                f"too many writes: retry in {wait:.1f} s",
                headers={"Retry-After": str(max(1, math.ceil(wait)))},
            )
        return tokens.name(token)

    Writer = Annotated[str, Depends(writer)]

    @app.exception_handler(Refused)
    async def refused(_: Request, exc: Refused) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(ControlLost)
    async def control_lost(_: Request, exc: ControlLost) -> JSONResponse:
        return JSONResponse({"detail": f"control process lost: {exc}"}, status_code=503)

    # -- reads ---------------------------------------------------------------------------------
    @read_get("/api/v1/state", summary="The junction now: signal, plan, controller, health")
    def state() -> dict[str, Any]:
        snap = engine.snapshot
        if not snap:
            raise HTTPException(503, "starting: no state yet")
        return {**snap, "writes_enabled": tokens.writes_enabled}

    @read_get("/api/v1/counts", summary="Stored counts and flows per lane per interval")
    def counts(
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
        before: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    ) -> dict[str, Any]:
        rows = engine.store.intervals(before=before, limit=limit)
        snap = engine.snapshot
        return {
            "intervals": rows,
            "current": snap.get("interval") if snap else None,
            "next_before": rows[0]["seq"] if rows else None,
        }

    @read_get("/api/v1/events", summary="The event log, newest last, paged")
    def events(
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
        after: Annotated[int | None, Query(ge=0, le=2**62)] = None,
        before: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    ) -> dict[str, Any]:
        rows = engine.store.events(after=after, before=before, limit=limit)
        return {
            "events": rows,
            "next_after": rows[-1]["seq"] if rows else after,
            "next_before": rows[0]["seq"] if rows else before,
        }

    @read_get("/api/v1/plans", summary="Plans of the controllers and the operators, paged")
    def plans(
        limit: Annotated[int, Query(ge=1, le=1000)] = 100,
        before: Annotated[int | None, Query(ge=1, le=2**62)] = None,
    ) -> dict[str, Any]:
        rows = engine.store.plans(before=before, limit=limit)
        return {"plans": rows, "next_before": rows[0]["seq"] if rows else None}

    @read_get("/api/v1/runs", summary="Each start of the service on this database")
    def runs() -> dict[str, Any]:
        return {"runs": engine.store.runs(), "current": engine.run_id}

    @read_get("/api/v1/timeline", summary="The signal's states over the last cycles")
    def timeline(cycles: Annotated[int, Query(ge=1, le=50)] = 3) -> dict[str, Any]:
        return engine.timeline(cycles)

    @read_get(
        "/api/v1/spat",
        summary="SPaT: per signal group (one link each) its SAE J2735 movement state and the "
        "window of its next change (minEndTime, maxEndTime, likelyTime; seconds and TimeMarks)",
        responses={503: {}},
    )
    def get_spat() -> dict[str, Any]:
        message = engine.spat
        if not message:
            raise HTTPException(503, "starting: no SPaT yet")
        return message

    @read_get(
        "/api/v1/nema",
        summary="The NEMA map: the phases of each stage, each signal group's phase, the detector "
        "channels, and atspm's detector configuration",
    )
    def get_nema() -> dict[str, Any]:
        return engine.nema_info()

    @read_get(
        "/api/v1/events.csv",
        summary="The hi-res event log (Indiana enumerations: TimeStamp,DeviceId,EventId,"
        "Parameter; UTC to the tenth), oldest first, since <= TimeStamp < until",
        response_class=Response,
        responses={200: {"content": {"text/csv": {}}}, 422: {}},
    )
    def events_csv(
        format_: Annotated[
            str, Query(alias="format", max_length=32, description="'indiana' (the only one)")
        ] = "indiana",
        since: Annotated[
            str | None, Query(max_length=64, description="ISO 8601 time (UTC if no offset)")
        ] = None,
        until: Annotated[
            str | None, Query(max_length=64, description="ISO 8601 time (UTC if no offset)")
        ] = None,
        limit: Annotated[int, Query(ge=1, le=HIRES_MAX)] = 100_000,
    ) -> Response:
        if format_ not in HIRES_FORMATS:
            raise HTTPException(
                422, f"format: expected one of {', '.join(HIRES_FORMATS)}, got {format_!r}"
            )
        lo, hi = _hires_time("since", since), _hires_time("until", until)
        rows = engine.hires_events(since=lo, until=hi, limit=limit + 1)
        truncated = len(rows) > limit
        lines = ["TimeStamp,DeviceId,EventId,Parameter"]
        lines += [f"{r.timestamp},{r.device_id},{r.event_id},{r.parameter}" for r in rows[:limit]]
        headers = {
            "Content-Disposition": 'attachment; filename="signalsight-hires.csv"',
            "Cache-Control": "no-store",
            "X-Truncated": "true" if truncated else "false",
        }
        return Response("\n".join(lines) + "\n", media_type="text/csv", headers=headers)

    @read_get("/api/v1/cameras", summary="The cameras and their health")
    def cameras() -> dict[str, Any]:
        health = engine.snapshot.get("health", {}).get("cameras", {}) if engine.snapshot else {}
        return {"cameras": [{"name": n, **health.get(n, {})} for n in engine.site.camera_names]}

    @read_get(
        "/api/v1/cameras/{name}.jpg",
        summary="The latest annotated frame of a camera (boxes, ids, sectors, counts; over a "
        "calibrated camera's lanes, sectors and metre grid)",
        response_class=Response,
        responses={200: {"content": {"image/jpeg": {}}}, 404: {}, 503: {}},
    )
    def camera_jpeg(name: Annotated[str, PathParam(max_length=64)]) -> Response:
        if name not in engine.site.camera_names:
            raise HTTPException(
                404, f"no camera {name!r}: expected one of {list(engine.site.camera_names)}"
            )
        latest = engine.site.cameras.get(name)
        if latest is None:
            raise HTTPException(503, f"camera {name!r} has no frame yet")
        cached = jpeg_cache.get(name)
        if cached is None or cached[0] != latest.index:
            cached = (latest.index, _jpeg(latest))
            jpeg_cache[name] = cached
        return Response(
            cached[1],
            media_type="image/jpeg",
            headers={"X-Frame-Index": str(cached[0]), "Cache-Control": "no-store"},
        )

    @read_get(
        "/api/v1/stream",
        summary="Server-sent events: state (on each signal change, and each second), spat (when "
        "a signal group's state or window moves), interval, event; resume with Last-Event-ID or "
        "?after=",
        response_class=StreamingResponse,
        responses={200: {"content": {"text/event-stream": {}}}},
    )
    async def stream(
        request: Request,
        after: Annotated[int | None, Query(ge=0, le=2**62)] = None,
        last_event_id: Annotated[str | None, Header()] = None,
        max_events: Annotated[int | None, Query(ge=1, le=1_000_000)] = None,
        max_s: Annotated[float | None, Query(gt=0, le=86_400)] = None,
    ) -> StreamingResponse:
        """``max_events`` / ``max_s``: end the stream after that many events or seconds."""
        start = after
        until = None if max_s is None else time.monotonic() + max_s
        if start is None and last_event_id and _EVENT_ID.fullmatch(last_event_id):
            start = int(last_event_id)  # ASCII digits, at most 18: '²' or 5000 digits are ignored
        if start is None:
            start = engine.broadcaster.last

        async def updates() -> Any:
            seen = start
            idle = 0.0
            sent = 0
            yield "retry: 2000\n\n"
            while True:
                if await request.is_disconnected():
                    return
                if until is not None and time.monotonic() >= until:
                    return
                items = engine.broadcaster.since(seen)
                if items and items[0][0] > seen + 1:
                    missed = items[0][0] - seen - 1
                    yield f"event: gap\ndata: {json.dumps({'missed': missed})}\n\n"
                for seq, kind, text in items:  # the JSON text, made once when published
                    yield f"id: {seq}\nevent: {kind}\ndata: {text}\n\n"
                    seen = seq
                    sent += 1
                    if max_events is not None and sent >= max_events:
                        return
                if items:
                    idle = 0.0
                else:
                    idle += 0.1
                    if idle >= 15.0:
                        idle = 0.0
                        yield ": keep-alive\n\n"
                await asyncio.sleep(0.1)

        return StreamingResponse(
            updates(),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
        )

    # -- writes --------------------------------------------------------------------------------
    @app.post(
        "/api/v1/plan",
        summary="Hold a fixed plan (checked by the guard; 422 if unsafe)",
        responses={401: {}, 403: {}, 422: {}, 429: {}},
    )
    def post_plan(body: PlanBody, who: Writer) -> Accepted:
        return Accepted(**engine.set_plan(body.greens_s, who))

    @app.post(
        "/api/v1/controller",
        summary="Switch the controller",
        responses={401: {}, 403: {}, 422: {}, 429: {}},
    )
    def post_controller(body: ControllerBody, who: Writer) -> Accepted:
        return Accepted(**engine.set_controller(body.name, dict(body.options), who))

    @app.post(
        "/api/v1/fallback",
        summary="Force the guard's fallback plan",
        responses={401: {}, 403: {}, 429: {}},
    )
    def post_fallback(body: FallbackBody, who: Writer) -> Accepted:
        return Accepted(**engine.force_fallback(body.reason, who))

    @app.post(
        "/api/v1/ack",
        summary="Acknowledge a fault (or any event) by its number",
        responses={401: {}, 403: {}, 404: {}, 429: {}},
    )
    def post_ack(body: AckBody, who: Writer) -> Accepted:
        try:
            return Accepted(**engine.acknowledge(body.event_seq, body.note, who))
        except LookupError as exc:
            raise HTTPException(404, str(exc)) from None

    # -- the dashboard -------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(STATIC / "index.html")

    if STATIC.is_dir():
        app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.add_middleware(_BodyLimit, limit=MAX_BODY)
    return app


def _hires_time(name: str, value: str | None) -> str | None:
    """A query's ISO 8601 time as the hi-res log's UTC ``YYYY-MM-DD HH:MM:SS.f``."""
    if value is None:
        return None
    try:
        t = dt.datetime.fromisoformat(value.strip())
        if t.tzinfo is not None:
            t = t.astimezone(dt.UTC).replace(tzinfo=None)
    except (ValueError, OverflowError):
        raise HTTPException(
            422, f"{name}: expected an ISO 8601 time such as 2026-01-05T07:00:00Z, got {value!r}"
        ) from None
    return (
        f"{t.year:04d}-{t.month:02d}-{t.day:02d} "
        f"{t.hour:02d}:{t.minute:02d}:{t.second:02d}.{t.microsecond // 100_000}"
    )


def _jpeg(latest: Any) -> bytes:
    import cv2

    from signalsight.vision.io import annotate_frame

    image = latest.image
    if latest.overlay is not None and latest.overlay.keep.shape[:2] == image.shape[:2]:
        image = latest.overlay.blend(image)  # the calibration under the boxes, sectors and counts
    if latest.result is not None:
        image = annotate_frame(
            image, latest.result.detections, latest.sectors, latest.result.totals
        )
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 80])
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise HTTPException(500, "could not encode the frame")
    return bytes(data)
