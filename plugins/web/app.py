"""The server's ASGI application: ``create_app(server) -> Starlette``.

The web page's routes (lipro_web.workshop), then the API's (lipro_web.api), behind the key and
body-size guard (lipro_web.guard). Error handling: ``on_lipro_error`` turns every LiproError
raised in a route (the web page's too) into ``{"error": "<its sentence>"}`` with its ``status``
(lipro_web.errors) or 422; routing errors and unexpected exceptions get the same shape.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

from lipro_web import workshop
from lipro_web.ahead import Serving
from lipro_web.api import api_routes
from lipro_web.errors import status_of
from lipro_web.guard import Guard
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import JSONResponse

from lipro_core.errors import LiproError

log = logging.getLogger("lipro.web")

__all__ = ["api_routes", "create_app"]


# -- error handlers --------------------------------------------------------------------------


async def on_lipro_error(request: Request, exc: LiproError) -> JSONResponse:
    """Any LiproError in a route: ``{"error": sentence}`` with its status (default 422)."""
    return JSONResponse({"error": str(exc)}, status_code=status_of(exc))


async def on_http_error(request: Request, exc: HTTPException) -> JSONResponse:
    what = {404: f"no such route {request.url.path}", 405: "method not allowed on this route"}
    return JSONResponse(
        {"error": what.get(exc.status_code, str(exc.detail))}, status_code=exc.status_code
    )


async def on_error(request: Request, exc: Exception) -> JSONResponse:
    log.exception("request %s %s", request.method, request.url.path)
    return JSONResponse(
        {"error": f"internal error: {type(exc).__name__}; see the server's log"},
        status_code=500,
    )


def create_app(server: Any) -> Starlette:
    """The ASGI application of ``server`` (a lipro_web.server.Server): the web page's routes
    (lipro_web.workshop) first, then the API; the job workers start and stop with it."""

    @contextlib.asynccontextmanager
    async def lifespan(app):
        server.events.bind(asyncio.get_running_loop())
        await run_in_threadpool(server.jobs.start)
        try:
            yield
        finally:
            await run_in_threadpool(app.state.ahead.close)
            await run_in_threadpool(server.jobs.shutdown)

    app = Starlette(
        routes=[*workshop.routes, *api_routes()],
        exception_handlers={
            LiproError: on_lipro_error,
            HTTPException: on_http_error,
            Exception: on_error,
        },
        lifespan=lifespan,
    )
    app.state.server = server
    app.state.ahead = workshop.ahead()  # layers planned while no request runs
    app.add_middleware(Serving)
    app.add_middleware(Guard, server=server)
    return app
