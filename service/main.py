"""The FastAPI application: ``create_app()`` builds it, ``imunoise serve`` runs it with uvicorn.

At start the schema is migrated, then the runtime (job queue, recorders, scheduler) starts; at
shutdown it stops cleanly (recordings flushed, interrupted jobs queued again).
"""

from __future__ import annotations

import logging
import math
from contextlib import asynccontextmanager

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from imunoise.analysis import __version__
from imunoise.service import db, runtime
from imunoise.service.config import settings

log = logging.getLogger("imunoise")


def _where(loc) -> str:
    parts = [str(p) for p in loc if p not in ("body",)]
    return ".".join(parts) or "body"


#: the largest request body of the JSON routes (a device, analysis options, a schedule: a few kB);
#: uploads have their own limit (IMUNOISE_MAX_UPLOAD_BYTES) and are streamed to disk
MAX_BODY_BYTES = 1024 * 1024
#: the routes whose bodies BodyLimit leaves alone (they stream and limit them themselves)
STREAMED = ("/api/v1/runs/upload",)


def _too_large() -> str:
    return (f"request body larger than {MAX_BODY_BYTES} bytes, the limit of this route "
            "(recordings go to POST /api/v1/runs/upload)")


class BodyLimit:
    """ASGI middleware: a request body of more than :data:`MAX_BODY_BYTES` is refused with 413.

    FastAPI reads a JSON body whole, and before the dependencies that check the token run, so
    without a limit anyone could make the service hold gigabytes. A ``Content-Length`` over the
    limit is answered at once, unread; a body without one is counted as it arrives."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("path") in STREAMED:
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or ()).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > MAX_BODY_BYTES:
            return await JSONResponse({"detail": _too_large()}, 413, headers={"Connection": "close"})(scope, receive, send)
        seen = 0

        async def counted():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > MAX_BODY_BYTES:
                    raise HTTPException(413, _too_large())
            return message

        return await self.app(scope, counted, send)


def _non_finite(x) -> bool:
    return isinstance(x, float) and not math.isfinite(x)


def _validation_detail(exc: RequestValidationError) -> str:
    msgs = []
    for e in exc.errors()[:5]:
        msg = f"{_where(e.get('loc', ()))}: {e.get('msg', 'invalid')}"
        if _non_finite(e.get("input")):  # NaN fails "greater than 0" too: say what it was
            msg += f" (must be a finite number, not {e['input']})"
        msgs.append(msg)
    return "; ".join(msgs) or "invalid request"


@asynccontextmanager
async def lifespan(app: FastAPI):
    db.upgrade()
    for d in (settings.runs_dir, settings.reports_dir, settings.tmp_dir):
        d.mkdir(parents=True, exist_ok=True)
    from imunoise.service import uploads

    if n := uploads.sweep_stale(settings.tmp_dir):
        log.info("removed %d upload(s) left unfinished by an earlier crash (%s)", n, settings.tmp_dir)
    runtime.start()
    log.info("imunoise %s on %s, jobs: %s", __version__, db.dialect(), "redis" if settings.broker_url else "embedded")
    try:
        yield
    finally:
        runtime.stop()


def create_app() -> FastAPI:
    from imunoise.service.api.routes import agents, analyses, dashboard, devices, docs, health, live, runs, schedules

    app = FastAPI(
        title="imunoise",
        version=__version__,
        description="IMU noise characterisation: devices, runs, analyses, exports, schedules, baselines.",
        lifespan=lifespan,
        docs_url=None,  # FastAPI's pages load their scripts from a CDN: ours are served (routes/docs.py)
        redoc_url=None,
    )
    api = "/api/v1"
    for r in (health.router, devices.router, devices.baselines_router, runs.router, analyses.router, schedules.router,
              agents.router):
        app.include_router(r, prefix=api)
    app.include_router(live.router, prefix=api)  # read-only data for the dashboard
    app.include_router(dashboard.router)  # the dashboard at / (web/), plotly.js from the package
    dashboard.mount(app)
    docs.mount(app)  # /docs and /redoc with their scripts from the package, no CDN

    app.add_middleware(BodyLimit)

    if settings.cors_origins:  # off unless asked for
        from fastapi.middleware.cors import CORSMiddleware

        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                           allow_headers=["Authorization", "Content-Type"])

    app.openapi = lambda: openapi(app)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        allow = allowed_methods(request.app, request.url.path)
        if allow and request.method not in allow.split(", "):
            # GET /api/v1/runs/upload reached GET /runs/{run_id} ("run_id: not an integer"): the
            # resource is /runs/upload, which takes POST only
            return JSONResponse({"detail": "Method Not Allowed"}, 405, headers={"Allow": allow})
        return JSONResponse({"detail": _validation_detail(exc), "errors": jsonable(exc.errors())}, 422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        headers = getattr(exc, "headers", None)
        if exc.status_code == 405 and (allow := allowed_methods(request.app, request.url.path)):
            headers = {**(headers or {}), "Allow": allow}
        return JSONResponse({"detail": detail}, exc.status_code, headers=headers)

    @app.exception_handler(Exception)
    async def _crash(request: Request, exc: Exception):
        log.exception("%s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error: {type(exc).__name__}"}, 500)

    return app


#: the responses every operation with a request body can get before its route runs (main.BodyLimit,
#: FastAPI's body parsing), declared in /openapi.json beside the route's own
BODY_RESPONSES = {
    "400": "The body cannot be decoded: it is not UTF-8 (a JSON syntax error is a 422).",
    "413": f"The request body is larger than {MAX_BODY_BYTES} bytes, the limit of this route.",
}
_VALIDATION = ("The request does not match the schema (`errors` lists each problem, field by field), or the "
               "route refuses one of its values (`detail` says which; no `errors`).")


def _calls(dependant) -> set:
    out = set()
    for d in dependant.dependencies:
        out.add(d.call)
        out |= _calls(d)
    return out


def api_routes(app: FastAPI) -> list:
    """The app's path operations (APIRoute, or the FastAPI's view of one in an included router:
    since FastAPI 0.16x ``app.routes`` holds included routers unflattened)."""
    from fastapi import routing

    if hasattr(routing, "iter_route_contexts"):
        return [r for r in routing.iter_route_contexts(app.routes) if isinstance(r.original_route, routing.APIRoute)]
    return [r for r in app.routes if isinstance(r, routing.APIRoute)]


def allowed_methods(app: FastAPI, path: str) -> str | None:
    """The ``Allow`` of a 405: every method of the path, not only those of the first route that
    matched it (Starlette's, which for OPTIONS /api/v1/devices said GET and left out POST). Where
    routes with fewer parameters match too (/runs/upload besides /runs/{run_id}), theirs."""
    from fastapi import routing

    routes = routing.iter_route_contexts(app.routes) if hasattr(routing, "iter_route_contexts") else app.routes
    found = []
    for r in routes:
        regex, methods = getattr(r, "path_regex", None), getattr(r, "methods", None)
        if regex is not None and methods and regex.match(path):
            found.append((len(getattr(r, "param_convertors", None) or {}), methods))
    if not found:
        return None
    fewest = min(n for n, _ in found)
    return ", ".join(sorted(set().union(*(m for n, m in found if n == fewest))))


def openapi(app: FastAPI) -> dict:
    """/openapi.json as the server behaves (FastAPI's extension point, ``app.openapi``), built once:

    - every 422 is :class:`~imunoise.service.schemas.ValidationFailed` (the handler of
      RequestValidationError in :func:`create_app` answers ``{"detail": str, "errors": [...]}``,
      not FastAPI's ``HTTPValidationError`` with ``detail`` a list), whether FastAPI added it or a
      route declared it;
    - security follows ``IMUNOISE_AUTH`` as the app runs with it: an operation behind
      ``WriteAccess`` requires the bearer token; one behind ``ReadAccess`` only with ``all`` (with
      the default, ``writes``, reads declare no security: they are public and ignore a token);
    - an operation with a request body declares 400 and 413 (:data:`BODY_RESPONSES`) unless it
      declares them itself (the upload's are its own: multipart, streamed);
    - every 4xx and 5xx is ``application/json`` (the exception handlers' JSONResponse), also on
      the routes whose 200 is HTML.

    tests/service/test_openapi_truth.py checks these against the server's answers."""
    if app.openapi_schema:
        return app.openapi_schema
    from fastapi.openapi.constants import REF_PREFIX
    from fastapi.openapi.utils import get_openapi

    from imunoise.service.api.deps import agent_access, read_access, write_access
    from imunoise.service.schemas import Error, ValidationFailed

    spec = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes,
                       openapi_version=app.openapi_version, tags=app.openapi_tags, servers=app.servers)
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})
    for model in (ValidationFailed, Error):
        js = model.model_json_schema(ref_template=REF_PREFIX + "{model}")
        schemas.update(js.pop("$defs", {}))
        schemas[model.__name__] = js
    guards = {}
    for route in api_routes(app):
        if route.include_in_schema:
            calls = _calls(route.dependant)
            for m in route.methods:
                guards[(route.path_format, m.lower())] = (
                    "write" if (write_access in calls or agent_access in calls) else
                    "read" if read_access in calls else None)
    bearer = next(iter(spec["components"].get("securitySchemes", {})), None)
    for path, item in spec.get("paths", {}).items():
        for method, op in item.items():
            responses = op.setdefault("responses", {})
            for status, r in responses.items():  # every error is JSON (create_app's handlers), on an
                content = r.get("content") or {}  # HTML route too, where FastAPI puts it under text/html
                if status[:1] in "45" and content and "application/json" not in content:
                    r["content"] = {"application/json": next(iter(content.values()))}
            if "422" in responses:
                responses["422"] = {"description": _VALIDATION, "content": {
                    "application/json": {"schema": {"$ref": REF_PREFIX + "ValidationFailed"}}}}
            if "requestBody" in op:
                for status, why in BODY_RESPONSES.items():
                    responses.setdefault(status, {"description": why, "content": {
                        "application/json": {"schema": {"$ref": REF_PREFIX + "Error"}}}})
            guard = guards.get((path, method))
            if bearer and (guard == "write" or (guard == "read" and settings.auth == "all")):
                op["security"] = [{bearer: []}]
            else:
                op.pop("security", None)
    text = repr(spec.get("paths"))
    for name in ("HTTPValidationError", "ValidationError"):
        if REF_PREFIX + name not in text and REF_PREFIX + name not in repr(schemas):
            schemas.pop(name, None)
    app.openapi_schema = spec
    return spec


def _strict(o):
    """``o`` with every NaN and infinity as its name ("nan", "inf"): Python's JSON parser accepts
    NaN, Infinity and 1e999 in a request, and an error list that echoes them back must still be
    strict JSON (the response encoder refuses non-finite floats)."""
    if _non_finite(o):
        return str(o)
    if isinstance(o, dict):
        return {k: _strict(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_strict(v) for v in o]
    return o


def jsonable(errors):
    from fastapi.encoders import jsonable_encoder

    try:
        return _strict(jsonable_encoder(errors))
    except Exception:
        return []


__all__ = ["create_app", "HTTPException"]
