"""The OctoPrint-compatible subset, so slicers' "send to OctoPrint" and OctoPrint clients work.

They act on the server's OctoPrint printer (``--octoprint-printer``, default the first). An
uploaded G-code file with ``print=true`` becomes a job like any other: every line passes the
guard before the first is sent.
"""

from __future__ import annotations

import shutil
from typing import Any

from lipro_web import files
from lipro_web.errors import BadRequest, Conflict
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from lipro_core import __version__

#: OctoPrint's state names for LIPRO's job states.
STATE_TEXT = {
    "running": "Printing",
    "pausing": "Pausing",
    "paused": "Paused",
}


def _server(request: Request) -> Any:
    return request.app.state.server


def _name(request: Request) -> str:
    return _server(request).octoprint_printer


async def _call(fn, *args, **kwargs):
    from lipro_web.api import call

    return await call(fn, *args, **kwargs)


async def version(request: Request) -> JSONResponse:
    """OctoPrint's version answer (slicers test the connection with it)."""
    return JSONResponse(
        {"api": "0.1", "server": __version__, "text": f"OctoPrint (LIPRO {__version__})"}
    )


async def server_info(request: Request) -> JSONResponse:
    """OctoPrint's server answer."""
    return JSONResponse({"version": __version__, "safemode": None})


async def _current(request: Request) -> tuple[dict, dict | None]:
    jobs = _server(request).jobs
    info = await _call(jobs.printer_info, _name(request))
    history = await _call(jobs.list, _name(request))
    active = next((j for j in history if j["id"] == info["job"]), None)
    return info, active or (history[0] if history else None)


def _state_text(info: dict, job: dict | None) -> str:
    if info["state"] == "halted":
        return "Error"
    if job is not None and info["job"] == job["id"]:
        return STATE_TEXT.get(job["state"], "Operational")
    return "Operational"


async def connection(request: Request) -> JSONResponse:
    """OctoPrint's connection answer: the printer is always connected."""
    info, job = await _current(request)
    port = info["port"]
    profile = {"id": "_default", "name": info["name"]}
    return JSONResponse(
        {
            "current": {
                "state": _state_text(info, job),
                "port": port,
                "baudrate": 115200,
                "printerProfile": "_default",
            },
            "options": {
                "ports": [port],
                "baudrates": [115200],
                "printerProfiles": [profile],
                "portPreference": port,
                "baudratePreference": 115200,
                "printerProfilePreference": "_default",
                "autoconnect": True,
            },
        }
    )


def _temperature(temps: dict, key: str) -> dict:
    actual, target = (temps.get(key) or [None, None])[:2]
    return {"actual": actual, "target": target, "offset": 0}


async def printer_state(request: Request) -> JSONResponse:
    """OctoPrint's printer answer: state flags and temperatures."""
    info, job = await _current(request)
    text = _state_text(info, job)
    temps = info["temperatures"]
    flags = {
        "operational": text != "Error",
        "printing": text == "Printing",
        "pausing": text == "Pausing",
        "paused": text == "Paused",
        "cancelling": False,
        "resuming": False,
        "finishing": False,
        "sdReady": False,
        "error": text == "Error",
        "ready": text == "Operational",
        "closedOrError": text == "Error",
    }
    body = {
        "temperature": {"tool0": _temperature(temps, "T"), "bed": _temperature(temps, "B")},
        "sd": {"ready": False},
        "state": {"text": text, "flags": flags},
    }
    return JSONResponse(body)


def _file_entry(meta: dict) -> dict:
    name = meta["path"].rsplit("/", 1)[-1]
    url = f"/api/files/local/{meta['path']}"
    return {
        "name": name,
        "path": meta["path"],
        "display": name,
        "type": "machinecode" if meta["kind"] == "gcode" else "model",
        "typePath": ["machinecode", "gcode"] if meta["kind"] == "gcode" else ["model"],
        "origin": "local",
        "size": meta["size"],
        "date": int(meta["modified"]),
        "refs": {"resource": url, "download": f"/api/v1/files/{meta['path']}"},
    }


async def job_state(request: Request) -> JSONResponse:
    """OctoPrint's job answer: the running (or last) job of the OctoPrint printer."""
    info, job = await _current(request)
    text = _state_text(info, job)
    selected = _server(request).selected.get(_name(request))
    name = job["file"] if job is not None else selected
    file = {"name": None, "path": None, "display": None, "origin": None, "size": None}
    if name is not None:
        short = name.rsplit("/", 1)[-1]
        file = {"name": short, "path": name, "display": short, "origin": "local", "size": None}
        path = _server(request).root / name
        if path.is_file():
            st = path.stat()
            file.update(size=st.st_size, date=int(st.st_mtime))
    progress = {"completion": None, "filepos": None, "printTime": None, "printTimeLeft": None}
    if job is not None:
        progress = {
            "completion": job["progress"],
            "filepos": None,
            "printTime": int(job["elapsed_s"]),
            "printTimeLeft": None if job["remaining_s"] is None else int(job["remaining_s"]),
            "printTimeLeftOrigin": "linear",
        }
    return JSONResponse(
        {
            "job": {"file": file, "estimatedPrintTime": None, "filament": None, "user": None},
            "progress": progress,
            "state": text,
        }
    )


async def job_command(request: Request) -> Response:
    """OctoPrint's job commands: start (the selected file), cancel, pause (pause/resume/toggle)."""
    from lipro_web.api import body_json

    data = await body_json(request)
    command = data.get("command")
    server, name = _server(request), _name(request)
    jobs = server.jobs
    info, job = await _current(request)
    active = job if job is not None and info["job"] == job["id"] else None
    if command == "start":
        selected = server.selected.get(name)
        if active is not None:
            raise Conflict(f"printer {name} is printing job {active['id']} already")
        if selected is None:
            raise Conflict("no file is selected; upload one with select=true first")
        await _call(jobs.create, selected, name)
    elif command == "cancel":
        if active is None:
            raise Conflict(f"printer {name} is not printing")
        await _call(jobs.cancel, active["id"])
    elif command == "pause":
        if active is None:
            raise Conflict(f"printer {name} is not printing")
        action = data.get("action", "toggle")
        paused = active["state"] == "paused"
        if action not in ("pause", "resume", "toggle"):
            raise BadRequest(f"action {action!r}: valid are pause, resume and toggle")
        if action == "pause" or (action == "toggle" and not paused):
            if not paused:
                await _call(jobs.pause, active["id"])
        elif paused:
            await _call(jobs.resume, active["id"])
    else:
        raise BadRequest(f"command {command!r}: valid are start, cancel and pause")
    return Response(status_code=204)


def _true(value: Any) -> bool:
    return str(value or "").strip().lower() in ("true", "1", "yes")


async def upload(request: Request) -> JSONResponse:
    """OctoPrint's upload: multipart ``file``, ``path`` (folder), ``select``, ``print``."""
    from lipro_web.api import upload as save_upload

    server, name = _server(request), _name(request)
    meta, form = await save_upload(request)
    start = _true(form.get("print"))
    if start or _true(form.get("select")):
        server.selected[name] = meta["path"]
    if start:
        await _call(server.jobs.create, meta["path"], name)
    entry = _file_entry(meta)
    return JSONResponse(
        {"done": True, "files": {"local": entry}},
        status_code=201,
        headers={"Location": str(request.url_for("octoprint_file", path=meta["path"]))},
    )


async def list_files(request: Request) -> JSONResponse:
    """OctoPrint's file list (``/api/files`` and ``/api/files/local``)."""
    root = _server(request).root
    entries = [_file_entry(m) for m in await _call(files.listing, root)]
    usage = shutil.disk_usage(root)
    return JSONResponse({"files": entries, "free": usage.free, "total": usage.total})


async def file_info(request: Request) -> JSONResponse:
    """One file's OctoPrint entry."""
    root = _server(request).root
    path = files.existing(root, request.path_params["path"])
    return JSONResponse(_file_entry(files.info(root, path)))


def routes() -> list:
    return [
        Route("/api/version", version, methods=["GET"]),
        Route("/api/server", server_info, methods=["GET"]),
        Route("/api/connection", connection, methods=["GET"]),
        Route("/api/printer", printer_state, methods=["GET"]),
        Route("/api/job", job_state, methods=["GET"]),
        Route("/api/job", job_command, methods=["POST"]),
        Route("/api/files", list_files, methods=["GET"]),
        Route("/api/files/local", list_files, methods=["GET"]),
        Route("/api/files/local", upload, methods=["POST"]),
        Route("/api/files/local/{path:path}", file_info, methods=["GET"], name="octoprint_file"),
    ]
