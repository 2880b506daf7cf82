"""The web workshop: the page at ``/``, its assets at ``/static``, and the data it shows.

``routes`` is mounted by ``lipro_web.app.create_app`` before the server's own API. The page's
data routes (all under ``/api``, so the server's key check covers them):

- ``GET /api/v1/files/{path}/export.stl|.3mf`` the finished solid (lipro_core.solid);
- ``GET /api/v1/preview/params/{path}`` the script's ``param()`` declarations;
- ``GET /api/v1/preview/mesh/{path}`` the solid (or ``?view=components``) as a mesh pack;
- ``GET /api/v1/preview/layer/{path}?k=K`` layer K: Section rings and tool paths (JSON;
  ``&paths=0``: the Section alone, sliced without planning the layer, which is faster);
- ``GET /api/v1/preview/bitmap/{path}?k=K`` a DLP layer's bitmap (PNG);
- ``GET /api/v1/preview/estimate/{path}`` time, material and layers of the whole job;
- ``GET /api/v1/preview/thumbnail/{path}`` a small picture of the part (PNG);
- ``GET|PUT|DELETE /api/v1/preview/presets/{path}`` the OpenSCAD-style ``NAME.p3d.json``;
- ``GET /api/v1/preview/schema/{tech}``, ``GET /api/v1/preview/profiles``;
- ``GET /api/v1/preview/examples``, ``POST /api/v1/preview/examples/{name}`` (copy to root).

A model's query is ``D=name=value`` (repeatable, like ``-D``), ``printer=NAME`` (its technology,
profile and settings) or ``tech=T&profile=P``, and ``set=key=value`` (like ``--set``). Every
computation runs in a worker thread and is cached by file, modification time and query
(lipro_web.preview); the mesh's encoding is lipro_web.meshpack's, the layer's lipro_web.layers'.
After an FFF layer has been answered, ``app.state.ahead`` (lipro_web.ahead) plans the layers
around it while no request runs.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
from lipro_web.ahead import Ahead
from lipro_web.errors import BadRequest, Conflict, NotFound
from lipro_web.layers import layer_answer, png
from lipro_web.meshpack import mesh_pack
from lipro_web.preview import AHEAD, Query, Work, Works, setting_text
from starlette.concurrency import run_in_threadpool
from starlette.middleware.gzip import GZipMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from lipro_core.errors import LiproError, ModelError, SettingsError

STATIC = Path(__file__).resolve().parent / "static"
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"  # a source checkout's examples
_THUMBNAILS = threading.Lock()


# --------------------------------------------------------------------------- requests


def _root(request: Request) -> Path:
    return Path(request.app.state.server.root)


def _file(request: Request, path: str | None = None) -> Path:
    """The file ``path`` (default: the route's) under the server's root, or NotFound."""
    rel = request.path_params["path"] if path is None else path
    root = _root(request).resolve()
    p = (root / rel).resolve()
    if rel.startswith("/") or "\x00" in rel or (p != root and root not in p.parents):
        raise BadRequest(f"{rel!r}: not a path inside the server's files")
    if not p.is_file():
        raise NotFound(f"{rel}: no such file")
    return p


def _works(request: Request) -> Works:
    state = request.app.state
    if not hasattr(state, "workshop"):
        state.workshop = Works()
    return state.workshop


def ahead() -> Ahead:
    """The app's thread that plans layers around the last one asked for (``app.state.ahead``)."""
    return Ahead(
        lambda work, k: layer_answer(work, k, True),
        lambda work, k: work.answered(("layer", k)),
        AHEAD,
    )


async def _work(request: Request, need_tech: bool = False) -> Work:
    path = _file(request)
    query = Query.of(request)
    if need_tech and not query.tech:
        raise SettingsError("choose a printer (printer=NAME) or a technology (tech=TECH)")
    label = request.path_params["path"]
    return await run_in_threadpool(_works(request).get, path, query, label)


# --------------------------------------------------------------------------- routes


def _binary(data: bytes, media: str, name: str | None = None) -> Response:
    headers = {"Cache-Control": "no-store"}
    if name:
        headers["Content-Disposition"] = f'attachment; filename="{name}"'
    return Response(data, media_type=media, headers=headers)


async def page(request: Request) -> Response:
    return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})


async def export(request: Request) -> Response:
    from lipro_core import solid

    suffix = "." + request.path_params["fmt"]
    solid.export_format(f"part{suffix}")  # .stl or .3mf, else one clear sentence
    work = await _work(request)

    def build() -> bytes:
        import tempfile

        mesh = work.solid()
        with tempfile.TemporaryDirectory() as tmp:
            out = solid.export(mesh, Path(tmp) / f"part{suffix}", work.path.stem)
            return out.read_bytes()

    data = await run_in_threadpool(build)
    media = "model/stl" if suffix == ".stl" else "model/3mf"
    return _binary(data, media, work.path.stem + suffix)


async def params(request: Request) -> Response:
    from lipro_core import model as model_mod

    path, query = _file(request), Query.of(request)
    label = request.path_params["path"]

    def describe() -> list[dict]:
        try:
            found = model_mod.describe_params(path, dict(query.params), reuse=True)
        except ModelError as exc:
            raise type(exc)(str(exc).replace(str(path), label)) from None
        return [p.to_dict() for p in found]

    return JSONResponse(await run_in_threadpool(describe))


async def mesh(request: Request) -> Response:
    work = await _work(request)
    view = request.query_params.get("view", "solid")
    if view not in ("solid", "components"):
        raise SettingsError(f"view={view!r}: expected solid or components")

    def build() -> bytes:
        if view == "solid":
            s = work.solid()
            meshes, volume = [(s, 1)], s.volume
        else:
            meshes, volume = [(c.mesh, c.op) for c in work.model.components], None
        info = {
            "view": view,
            "bounds": np.asarray(work.model.bounds).tolist(),
            "build_volume": None if work.volume is None else np.asarray(work.volume).tolist(),
            "volume": volume,
            "layers": work.layer_count,
        }
        return mesh_pack(meshes, info)

    return _binary(await run_in_threadpool(build), "application/octet-stream")


def _layer_index(request: Request) -> int:
    text = request.query_params.get("k", "0")
    try:
        return int(text)
    except ValueError:
        raise SettingsError(f"k={text!r}: a layer number is a whole number from 0") from None


async def layer(request: Request) -> Response:
    work = await _work(request, need_tech=True)
    k = _layer_index(request)
    paths = request.query_params.get("paths", "1") not in ("0", "false", "no")
    data = await run_in_threadpool(layer_answer, work, k, paths)
    if work.technology.outputs & {"paths"}:  # tool paths take a while: plan the next ones now
        request.app.state.ahead.after(work, k)
    return Response(data, media_type="application/json")


async def bitmap(request: Request) -> Response:
    work = await _work(request, need_tech=True)
    k = _layer_index(request)

    def build() -> bytes:
        image = work.layer(k).image
        if image is None:
            raise NotFound(f"layer {k}: technology {work.technology.name!r} makes no bitmap")
        return png(image)

    return _binary(await run_in_threadpool(build), "image/png")


async def estimate(request: Request) -> Response:
    work = await _work(request, need_tech=True)
    return JSONResponse(await run_in_threadpool(work.estimate))


async def thumbnail(request: Request) -> Response:
    path = _file(request)
    if path.suffix.lower() not in (".p3d", ".stl"):
        raise NotFound(f"{request.path_params['path']}: no thumbnail for this kind of file")
    data = Path(request.app.state.server.data)
    stamp = f"{path}:{path.stat().st_mtime_ns}".encode()
    out = data / "thumbnails" / (hashlib.sha1(stamp).hexdigest() + ".png")

    def build() -> None:
        from lipro_core.geometry.render import render

        work = Work(path, Query())  # not cached: thumbnails must not push out the previews
        with _THUMBNAILS:  # one at a time, so the open file's previews come first
            work.load(request.path_params["path"])
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{threading.get_ident()}.png")
        with _THUMBNAILS:
            try:
                render(work.solid(), tmp, size=(160, 120))
            except ModelError:  # an open component: its parts, not the solid
                render(work.model.meshes, tmp, size=(160, 120))
        os.replace(tmp, out)

    if not out.exists():
        await run_in_threadpool(build)
    return FileResponse(out, media_type="image/png", headers={"Cache-Control": "no-cache"})


# -- presets -------------------------------------------------------------------


def read_presets(script: Path) -> dict:
    from lipro_core import presets as presets_mod

    p = presets_mod.preset_file(script)
    if not p.exists():
        return {"fileFormatVersion": "1", "parameterSets": {}}
    return presets_mod.read(p)


async def presets(request: Request) -> Response:
    from lipro_core.presets import preset_file

    script = _file(request)
    if request.method == "GET":
        return JSONResponse(read_presets(script))
    if request.method == "DELETE":
        data = read_presets(script)
        name = request.query_params.get("name", "")
        if data["parameterSets"].pop(name, None) is None:
            raise NotFound(f"{preset_file(script).name} has no preset {name!r}")
    else:
        try:
            body = json.loads(await request.body() or b"{}")
        except ValueError:
            raise LiproError(
                'the preset is not JSON; send {"name": ..., "values": {...}}'
            ) from None
        name, values = body.get("name"), body.get("values")
        if not isinstance(name, str) or not name.strip() or not isinstance(values, dict):
            raise LiproError('a preset needs {"name": "...", "values": {"param": value, ...}}')
        data = read_presets(script)
        data["parameterSets"][name.strip()] = {k: setting_text(v) for k, v in values.items()}
    preset_file(script).write_text(json.dumps(data, indent=2) + "\n")
    return JSONResponse(data)


# -- technologies and examples -------------------------------------------------------


async def schema(request: Request) -> Response:
    from lipro_core import plugins, profiles

    tech = plugins.technology(request.path_params["tech"])
    profile = request.query_params.get("profile") or None
    values = profiles.resolve(tech, profile)
    out = []
    for s in profiles.schema_for(tech).values():
        out.append(
            {
                "name": s.name,
                "type": s.type,
                "unit": s.unit,
                "default": s.default,
                "value": values[s.name],
                "minimum": s.minimum,
                "maximum": s.maximum,
                "choices": list(s.choices) if s.choices else None,
                "help": s.help,
                "range": s.range_text(),
            }
        )
    return JSONResponse(json.loads(json.dumps(out, default=str)))


async def profile_list(request: Request) -> Response:
    from lipro_core import profiles

    tech = request.query_params.get("tech")
    rows = [
        {"name": p.name, "technology": p.technology, "description": p.description}
        for p in profiles.bundled()
        if not tech or p.technology == tech
    ]
    return JSONResponse(rows)


def examples() -> list[Path]:
    return sorted(EXAMPLES.glob("*.p3d")) if EXAMPLES.is_dir() else []


async def example_list(request: Request) -> Response:
    return JSONResponse([{"name": p.name, "size": p.stat().st_size} for p in examples()])


async def example_copy(request: Request) -> Response:
    name = request.path_params["name"]
    found = {p.name: p for p in examples()}
    if name not in found:
        raise NotFound(f"no example {name!r}; examples: {', '.join(found) or 'none'}")
    root = _root(request)
    src = found[name]
    target = root / name
    if target.exists():
        raise Conflict(f"{name} exists already; rename or delete it first")
    shutil.copyfile(src, target)
    for data in EXAMPLES.glob(src.stem + "_*"):  # the data files it loads (bishop_profile.csv)
        if data.suffix != ".p3d" and not (root / data.name).exists():
            shutil.copyfile(data, root / data.name)
    return JSONResponse({"path": name, "size": target.stat().st_size}, status_code=201)


def _api(path: str, endpoint: Callable, methods: tuple[str, ...] = ("GET",)) -> Route:
    return Route("/api/v1/preview/" + path, endpoint, methods=list(methods))


routes = [
    Route("/", page),
    Mount(
        "/static",
        app=GZipMiddleware(StaticFiles(directory=STATIC, check_dir=False), minimum_size=1024),
        name="static",
    ),
    Route("/api/v1/files/{path:path}/export.{fmt:str}", export, methods=["GET"]),
    _api("params/{path:path}", params),
    _api("mesh/{path:path}", mesh),
    _api("layer/{path:path}", layer),
    _api("bitmap/{path:path}", bitmap),
    _api("estimate/{path:path}", estimate),
    _api("thumbnail/{path:path}", thumbnail),
    _api("presets/{path:path}", presets, ("GET", "PUT", "DELETE")),
    _api("schema/{tech}", schema),
    _api("profiles", profile_list),
    _api("examples", example_list),
    _api("examples/{name}", example_copy, ("POST",)),
]
