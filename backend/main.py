"""The ASGI app: ``uvicorn backend.main:app``.

Serves the API (no prefix), the OpenAPI schema at ``/openapi.json`` and, when ``frontend/`` is
present, the dashboard: ``GET /`` is ``frontend/index.html`` and ``/static/*`` the folder.
Migrations are not run here: ``alembic upgrade head`` runs before the app (serve.sh, compose).
"""

from __future__ import annotations

import functools
import gc
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.middleware.gzip import GZipMiddleware
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend import cache, problems, sandbox
from backend.auth import check_deployment
from backend.deps import ReadAccess
from backend.disconnect import CancelOnDisconnect
from backend.plotlyjs import plotly_bundle
from backend.problems import PayloadTooLarge
from backend.routes import access, conventions, exports, health, jobs, subjects, trials
from backend.schemas import Problem
from backend.security import SecurityHeaders
from backend.settings import Settings, get_settings

ROOT = Path(__file__).resolve().parents[1]
FRONTEND = ROOT / "frontend"
GZIP_MIN_BYTES = 64 * 1024
NO_TELEMETRY: dict[str, Any] = {"tracing": False, "metrics": False, "logs": False}


class UploadLimit:
    """Refuses request bodies over ``max_upload_bytes``: by Content-Length up front, and by
    counting streamed bytes (chunked uploads carry no length)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            await self._refuse(scope, send)
            return
        received = 0

        async def counted() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.limit:
                    raise PayloadTooLarge(self.limit)
            return message

        await self.app(scope, counted, send)

    async def _refuse(self, scope: Scope, send: Send) -> None:
        exc = PayloadTooLarge(self.limit)
        response = problems.problem(
            Request(scope), 413, exc.detail, type_=exc.type_, title=exc.title
        )
        response.headers["Connection"] = "close"
        await response(scope, _drain, send)


async def _drain() -> Message:
    return {"type": "http.disconnect"}


@asynccontextmanager
async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
    check_deployment()  # REACHLAB_REQUIRE_AUTH without any key: refuse to serve
    # The readers' libraries (scipy, shapely: 0.7 s) are imported now, not by the first upload.
    # They and the rest leave ~10^5 long-lived objects that every full collection would scan
    # again while requests wait: move them out of the collector's sight.
    import reachlab.analysis  # noqa: F401

    readers = start_readers(get_settings())
    cache.start_feed(get_settings().database_url)  # the polled answers, kept until they change
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        cache.stop_feed()
        sandbox.install(None)
        if readers is not None:
            readers.close()


def start_readers(settings: Settings) -> sandbox.Sandbox | None:
    """The reader processes that parse this API process's uploads (None: parse in-process)."""
    if settings.reader_processes == 0:
        return None
    readers = sandbox.Sandbox(
        settings.reader_processes,
        memory_mb=settings.reader_memory_mb,
        time_limit=settings.reader_time_limit,
        cpu_seconds=settings.reader_cpu_seconds,
        cpu_per_mb=settings.reader_cpu_per_mb,
        wait=settings.reader_wait,
        preload=("reachlab._c3d_native", "reachlab.io"),
    ).start()
    sandbox.install(readers)
    return readers


def _form_fields_not_null(schema: dict[str, Any]) -> dict[str, Any]:
    """A multipart field is a string or a file, never JSON null: an optional one is left out.
    FastAPI documents ``X | None`` form fields as ``anyOf [X, null]``, which clients (and
    Schemathesis) then send as the text "null"."""
    for path_item in schema.get("paths", {}).values():
        for op in path_item.values():
            content = op.get("requestBody", {}).get("content", {}) if isinstance(op, dict) else {}
            ref = content.get("multipart/form-data", {}).get("schema", {}).get("$ref", "")
            body = schema.get("components", {}).get("schemas", {}).get(ref.rsplit("/", 1)[-1])
            for name, prop in (body or {}).get("properties", {}).items():
                kept = [s for s in prop.get("anyOf", []) if s != {"type": "null"}]
                if len(kept) == 1 and "anyOf" in prop:
                    del prop["anyOf"]
                    body["properties"][name] = {**kept[0], **prop}
    return schema


PLOTLY_PATH = "/static/vendor/plotly-{version}.min.js"
ICON = ROOT / "reachlab" / "report" / "favicon.svg"
YEAR = 365 * 24 * 3600


def plotly_src() -> str:
    return PLOTLY_PATH.format(version=plotly_bundle()[0])


def plotly_response(request: Request, cache_control: str) -> Response:
    version, raw, packed = plotly_bundle()
    headers = {"Cache-Control": cache_control, "Vary": "Accept-Encoding", "ETag": f'"{version}"'}
    if request.headers.get("if-none-match") == headers["ETag"]:
        return Response(status_code=304, headers=headers)
    # 4.8 MB as 1.5 MB (gzip 6, made once per process; the middleware's level 1 gives 1.7)
    if "gzip" in request.headers.get("accept-encoding", ""):
        headers["Content-Encoding"] = "gzip"
        return Response(packed, media_type="text/javascript", headers=headers)
    return Response(raw, media_type="text/javascript", headers=headers)


async def _versioned_plotly(request: Request) -> Response:
    if request.path_params["version"] != plotly_bundle()[0]:
        return Response("not this server's plotly.js version", 404, media_type="text/plain")
    # the address names the version: a browser keeps it until the package changes
    return plotly_response(request, f"public, max-age={YEAR}, immutable")


async def _favicon(_request: Request) -> Response:
    # one icon for the dashboard and the study report (which inlines it)
    return FileResponse(
        ICON,
        media_type="image/svg+xml",
        headers={"Cache-Control": "public, max-age=86400"},
    )


@functools.cache
def dashboard_page(page: Path) -> str:
    """index.html with the versioned address of the Plotly bundle, loaded only by the views
    with figures (frontend/ui.js reads it from <html data-plotly>)."""
    return page.read_text().replace(
        'data-plotly="/static/plotly.min.js"', f'data-plotly="{plotly_src()}"'
    )


class RevalidatedStatic(StaticFiles):
    """The dashboard's own files: the browser asks again each time (a 304 while unchanged),
    never running yesterday's app.js against today's API."""

    def file_response(self, *args: Any, **kwargs: Any) -> Response:
        response = super().file_response(*args, **kwargs)
        response.headers.setdefault("Cache-Control", "no-cache")
        return response


def create_app() -> FastAPI:
    settings = get_settings()
    app = FastAPI(
        # FastAPI's OpenTelemetry hooks asked the OTel globals (and the environment) three
        # times per request, ~7 % of a polled answer's CPU: on only where OTel is configured.
        telemetry=None if any(k.startswith("OTEL_") for k in os.environ) else NO_TELEMETRY,
        lifespan=lifespan,
        title="reachlab",
        version="0.1.0",
        description="Optimal control and inverse optimal control of arm reaching, as a service.",
        # Swagger UI and ReDoc load their scripts from a CDN, which these machines cannot reach:
        # the schema itself is at /openapi.json and the dashboard links to it.
        docs_url=None,
        redoc_url=None,
    )
    problems.install(app)
    # Open: /health, /session (says only whether keys are in use), the dashboard shell and
    # /openapi.json.  Everything else needs a key once any exists (backend/auth.py).
    for router in (health.router, access.router):
        app.include_router(router)
    for router in (subjects.router, trials.router, jobs.router, exports.router, conventions.router):
        app.include_router(router, dependencies=[ReadAccess])

    @app.get("/", include_in_schema=False, response_model=None)
    def index() -> HTMLResponse:
        page = FRONTEND / "index.html"
        if page.is_file():
            return HTMLResponse(dashboard_page(page), headers={"Cache-Control": "no-cache"})
        return HTMLResponse("<p>reachlab API: see <a href='/openapi.json'>/openapi.json</a></p>")

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def plotly_js(request: Request) -> Response:
        # the unversioned address (scripts, older pages): revalidated on every use
        return plotly_response(request, "no-cache")

    # Static assets outside the API's routes table (like the /static mount below): the
    # versioned Plotly bundle the dashboard loads, and the icon browsers ask for by themselves.
    app.add_route(PLOTLY_PATH, _versioned_plotly, include_in_schema=False)
    app.add_route("/favicon.ico", _favicon, include_in_schema=False)
    app.mount("/static", RevalidatedStatic(directory=FRONTEND, check_dir=False), name="static")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title,
                version=app.version,
                description=app.description,
                routes=app.routes,
            )
            schema.setdefault("components", {}).setdefault("schemas", {})["Problem"] = (
                Problem.model_json_schema(ref_template="#/components/schemas/{model}")
            )
            app.openapi_schema = problems.document(_form_fields_not_null(schema))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_middleware(UploadLimit, limit=settings.max_upload_bytes)
    # Large bodies only (a study's result is ~40 MB of JSON, 2.2x smaller gzipped), at level 1:
    # Starlette's default level 9 takes 12x the CPU for 6 % fewer bytes.
    app.add_middleware(GZipMiddleware, minimum_size=GZIP_MIN_BYTES, compresslevel=1)
    app.add_middleware(SecurityHeaders)  # on every response, errors included
    app.add_middleware(CancelOnDisconnect)  # a gone client's request stops whole
    # Outermost: an unchanged polled answer costs no routing (backend/cache.py).
    app.add_middleware(cache.FastPath, gzip_min_bytes=GZIP_MIN_BYTES)
    return app


app = create_app()
