"""The API's routes: printers, files, jobs and the live events (``api_routes()``).

Request bodies are JSON objects of at most ``JSON_LIMIT`` bytes (files: ``--max-upload``,
checked by lipro_web.guard); a field of the wrong type is a BadRequest naming it. The blocking
calls of the job manager run in a thread (``call``).
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from lipro_web import files
from lipro_web.errors import BadRequest, TooLarge
from lipro_web.openapi import openapi
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

#: The largest JSON request body (bytes).
JSON_LIMIT = 1 << 20


# -- helpers ---------------------------------------------------------------------------------


async def body_json(request: Request) -> dict:
    raw = await request.body()
    if len(raw) > JSON_LIMIT:
        raise TooLarge(f"the JSON body is larger than {JSON_LIMIT} bytes")
    if not raw.strip():
        return {}
    try:
        data = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as e:
        raise BadRequest(f"the request body is not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise BadRequest("the request body must be a JSON object ({...})")
    return data


def field(data: dict, name: str, kind: type | tuple, default: Any = None, required=False):
    """``data[name]`` checked for its JSON type; BadRequest naming the field otherwise."""
    if name not in data or data[name] is None:
        if required:
            raise BadRequest(f"the request needs {name!r}")
        return default
    value = data[name]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        names = {str: "a string", dict: "an object", int: "a whole number"}
        want = names.get(kind, "of another type") if isinstance(kind, type) else "of another type"
        raise BadRequest(f"{name!r} must be {want}, not {json.dumps(value)}")
    return value


def server_of(request: Request) -> Any:
    return request.app.state.server


async def call(fn, *args, **kwargs):
    """Run a blocking manager call off the event loop."""
    return await run_in_threadpool(fn, *args, **kwargs)


# -- printers --------------------------------------------------------------------------------


async def printers(request: Request) -> JSONResponse:
    """The printers with their state and job."""
    jobs = server_of(request).jobs
    return JSONResponse([await call(jobs.printer_info, n) for n in jobs.printers])


async def printer(request: Request) -> JSONResponse:
    """One printer."""
    jobs = server_of(request).jobs
    return JSONResponse(await call(jobs.printer_info, request.path_params["name"]))


async def emergency_stop(request: Request) -> JSONResponse:
    """M112 (DLP: projector dark, stage stopped) at once."""
    jobs = server_of(request).jobs
    return JSONResponse(await call(jobs.emergency_stop, request.path_params["name"]))


# -- files -----------------------------------------------------------------------------------


async def list_files(request: Request) -> JSONResponse:
    """Every file under the root: path, kind, size, modified."""
    return JSONResponse(await call(files.listing, server_of(request).root))


async def download(request: Request) -> Response:
    """A file's bytes."""
    path = files.existing(server_of(request).root, request.path_params["path"])
    return FileResponse(path)


async def put_file(request: Request) -> JSONResponse:
    """Upload the raw body to the path (201 new, 200 replaced)."""
    server = server_of(request)
    meta, created = await files.save(
        server.root, request.path_params["path"], request.stream(), server.max_upload
    )
    return JSONResponse(meta, status_code=201 if created else 200)


async def upload(request: Request, folder_field: str = "path") -> tuple[dict, Any]:
    """A multipart upload (``file``, optional folder ``path``) saved under the root."""
    server = server_of(request)
    try:
        form = await request.form(max_files=1, max_fields=20)
    except TooLarge:
        raise
    except Exception as e:  # python-multipart's parse errors
        raise BadRequest(f"the upload is not a valid multipart form ({e})") from None
    item = form.get("file")
    if item is None or not hasattr(item, "read"):
        raise BadRequest("the upload needs a multipart field 'file' with the file")
    name = (item.filename or "").replace("\\", "/").rsplit("/", 1)[-1]
    if not name:
        raise BadRequest("the uploaded file has no name")
    folder = str(form.get(folder_field) or "").strip("/")
    rel = f"{folder}/{name}" if folder else name

    async def chunks():
        while chunk := await item.read(1 << 16):
            yield chunk

    meta, _ = await files.save(server.root, rel, chunks(), server.max_upload)
    return meta, form


async def post_file(request: Request) -> JSONResponse:
    """Multipart upload: ``file``, optional folder ``path``."""
    meta, _ = await upload(request)
    return JSONResponse(meta, status_code=201)


async def delete_file(request: Request) -> Response:
    """Delete a file (or an empty folder)."""
    await call(files.delete, server_of(request).root, request.path_params["path"])
    return Response(status_code=204)


async def move_file(request: Request) -> JSONResponse:
    """Move or rename: ``{"to": "new/path"}``."""
    data = await body_json(request)
    to = field(data, "to", str, required=True)
    meta = await call(files.move, server_of(request).root, request.path_params["path"], to)
    return JSONResponse(meta)


# -- jobs ------------------------------------------------------------------------------------


async def list_jobs(request: Request) -> JSONResponse:
    """Every job, newest first (``?printer=NAME``)."""
    jobs = server_of(request).jobs
    return JSONResponse(await call(jobs.list, request.query_params.get("printer")))


async def create_job(request: Request) -> JSONResponse:
    """Validate and queue a job: file, printer, params, settings, layers, pause_at."""
    data = await body_json(request)
    jobs = server_of(request).jobs
    file = field(data, "file", str, required=True)
    files.existing(server_of(request).root, file)
    name = field(data, "printer", str, required=True)
    jobs.printer(name)
    job = await call(
        jobs.create,
        file,
        name,
        params=field(data, "params", dict, {}),
        settings=field(data, "settings", dict, {}),
        layers=field(data, "layers", str),
        pause_at=field(data, "pause_at", int),
    )
    return JSONResponse(job, status_code=201)


def _job_id(request: Request) -> int:
    return int(request.path_params["id"])


async def get_job(request: Request) -> JSONResponse:
    """One job with its progress, settings and changes."""
    return JSONResponse(await call(server_of(request).jobs.get, _job_id(request)))


async def job_history(request: Request) -> JSONResponse:
    """Every state a job went through: at, state, layer, message."""
    jobs = server_of(request).jobs
    job = await call(jobs.get, _job_id(request))
    rows = await call(jobs.store.history, job["id"])
    return JSONResponse([{k: r[k] for k in ("at", "state", "layer", "message")} for r in rows])


async def patch_job(request: Request) -> JSONResponse:
    """Change settings/params while paused; the job continues with them from its layer."""
    data = await body_json(request)
    unknown = sorted(set(data) - {"settings", "params"})
    if unknown:
        from lipro_web.printing import refuse

        refuse(dict.fromkeys(unknown))
        raise BadRequest(f"unknown field {unknown[0]!r}; a change has 'settings' and 'params'")
    job = await call(
        server_of(request).jobs.change,
        _job_id(request),
        field(data, "settings", dict, {}),
        field(data, "params", dict, {}),
    )
    return JSONResponse(job)


async def job_action(request: Request) -> JSONResponse:
    """pause (optional ``{"at": LAYER}``), resume, cancel, move ``{"before": ID|null}``."""
    jobs = server_of(request).jobs
    action, job_id = request.path_params["action"], _job_id(request)
    data = await body_json(request)
    if action == "pause":
        job = await call(jobs.pause, job_id, field(data, "at", int))
    elif action == "resume":
        job = await call(jobs.resume, job_id)
    elif action == "cancel":
        job = await call(jobs.cancel, job_id)
    elif action == "move":
        job = await call(jobs.move, job_id, field(data, "before", int))
    else:
        raise HTTPException(404)
    return JSONResponse(job)


# -- events ----------------------------------------------------------------------------------


async def events(ws: WebSocket) -> None:
    """Live events as JSON text messages; the first is ``hello`` with the current state."""
    server = ws.app.state.server
    bus = server.events
    queue = bus.subscribe()
    try:
        await ws.accept()
        jobs = server.jobs
        hello = {
            "event": "hello",
            "printers": [await call(jobs.printer_info, n) for n in jobs.printers],
            "jobs": await call(jobs.list),
        }
        await ws.send_json(hello)
        closed = asyncio.ensure_future(ws.receive())
        while True:
            get = asyncio.ensure_future(queue.get())
            done, _ = await asyncio.wait({get, closed}, return_when=asyncio.FIRST_COMPLETED)
            if closed in done:
                get.cancel()
                break
            await ws.send_json(get.result())
    except WebSocketDisconnect:
        pass
    finally:
        bus.unsubscribe(queue)


def api_routes() -> list:
    from lipro_web import octoprint

    routes = [
        Route("/api/v1/printers", printers, methods=["GET"]),
        Route("/api/v1/printers/{name}", printer, methods=["GET"]),
        Route("/api/v1/printers/{name}/emergency-stop", emergency_stop, methods=["POST"]),
        Route("/api/v1/files", list_files, methods=["GET"]),
        Route("/api/v1/files", post_file, methods=["POST"]),
        Route("/api/v1/files/{path:path}/move", move_file, methods=["POST"]),
        Route("/api/v1/files/{path:path}", download, methods=["GET"]),
        Route("/api/v1/files/{path:path}", put_file, methods=["PUT"]),
        Route("/api/v1/files/{path:path}", delete_file, methods=["DELETE"]),
        Route("/api/v1/jobs", list_jobs, methods=["GET"]),
        Route("/api/v1/jobs", create_job, methods=["POST"]),
        Route("/api/v1/jobs/{id:int}", get_job, methods=["GET"]),
        Route("/api/v1/jobs/{id:int}", patch_job, methods=["PATCH"]),
        Route("/api/v1/jobs/{id:int}/history", job_history, methods=["GET"]),
        Route("/api/v1/jobs/{id:int}/{action}", job_action, methods=["POST"]),
        WebSocketRoute("/api/v1/events", events),
        *octoprint.routes(),
    ]
    description = openapi(routes)

    async def openapi_json(request: Request) -> JSONResponse:
        """This description."""
        return JSONResponse(description)

    return [Route("/api/v1/openapi.json", openapi_json, methods=["GET"]), *routes]
