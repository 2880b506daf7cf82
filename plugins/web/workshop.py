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
computation runs in a worker thread and is cached by file, modification time and query.
The mesh pack: ``b"LPM1"``, a little-endian uint32 length L, L bytes of JSON (``meshes``: one
``{"op", "vertices", "triangles"}`` per mesh, ``bounds``, ``build_volume``, ``triangles``,
``volume``), then per mesh its float32 xyz positions and uint32 triangle indices.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import struct
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from starlette.concurrency import run_in_threadpool
from starlette.middleware.gzip import GZipMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from lipro_core.errors import LiproError, ModelError, SettingsError

STATIC = Path(__file__).resolve().parent / "static"
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"  # a source checkout's examples
CACHE = 6  # models kept loaded (each with its solid and planned layers)
LAYERS = 32  # planned layers kept per model
_THUMBNAILS = threading.Lock()


class NotFound(LiproError):
    """A file, printer, layer or example that does not exist (HTTP 404)."""

    status = 404


class BadPath(LiproError):
    """A path that leaves the server's files (HTTP 400)."""

    status = 400


class Conflict(LiproError):
    """The action would replace an existing file (HTTP 409)."""

    status = 409


# --------------------------------------------------------------------------- requests


def _root(request: Request) -> Path:
    return Path(request.app.state.server.root)


def _file(request: Request, path: str | None = None) -> Path:
    """The file ``path`` (default: the route's) under the server's root, or NotFound."""
    rel = request.path_params["path"] if path is None else path
    root = _root(request).resolve()
    p = (root / rel).resolve()
    if rel.startswith("/") or "\x00" in rel or (p != root and root not in p.parents):
        raise BadPath(f"{rel!r}: not a path inside the server's files")
    if not p.is_file():
        raise NotFound(f"{rel}: no such file")
    return p


def _setting_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(_setting_text(v) for v in value)
    return str(value)


@dataclass(frozen=True)
class Query:
    """What a model is computed for: its parameters and the technology's settings."""

    params: tuple[tuple[str, str], ...] = ()
    tech: str | None = None
    profile: str | None = None
    overrides: tuple[str, ...] = ()

    @classmethod
    def of(cls, request: Request) -> Query:
        q = request.query_params
        params = []
        for item in q.getlist("D"):
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise SettingsError(f"D={item!r}: expected name=value, for example D=blades=6")
            params.append((name.strip(), value.strip()))
        tech, profile, overrides = q.get("tech"), q.get("profile") or None, []
        name = q.get("printer")
        if name:
            printers = request.app.state.server.printers
            if name not in printers:
                raise NotFound(
                    f"printer {name!r} does not exist; printers: {', '.join(printers) or 'none'}"
                )
            printer = printers[name]
            tech, profile = printer.technology, profile or printer.profile
            overrides = [f"{k}={_setting_text(v)}" for k, v in (printer.settings or {}).items()]
        overrides += q.getlist("set")
        return cls(tuple(params), tech, profile, tuple(overrides))


# --------------------------------------------------------------------------- work


@dataclass
class Work:
    """One model file at one query: loaded, placed, and what has been computed from it."""

    path: Path
    query: Query
    model: Any = None
    job: Any = None  # the technology's Job: its one Slicer keeps the Sections it cut
    volume: Any = None
    lock: threading.Lock = field(default_factory=threading.Lock)  # the Job's plans and slices
    solid_lock: threading.Lock = field(default_factory=threading.Lock)
    loading: threading.Lock = field(default_factory=threading.Lock)
    loaded: bool = False
    _solid: Any = None
    _plans: OrderedDict = field(default_factory=OrderedDict)
    _estimate: dict | None = None

    @property
    def technology(self):
        return None if self.job is None else self.job.technology

    @property
    def settings(self):
        return None if self.job is None else self.job.settings

    @property
    def layer_count(self) -> int:
        return 0 if self.job is None else self.job.layer_count

    def load(self, label: str) -> None:
        from lipro_core import model as model_mod
        from lipro_core import plugins, profiles, runner, solid
        from lipro_core.placement import place

        params = dict(self.query.params)
        try:
            if self.query.tech:
                technology = plugins.technology(self.query.tech)
                settings = profiles.resolve(technology, self.query.profile, self.query.overrides)
                loaded = model_mod.load(self.path, params)
                runner.check_components(loaded, settings)
                self.volume = np.asarray(technology.build_volume(settings), float)
                self.model = place(loaded, self.volume, bool(settings.get("center", True)))
                self.job = technology.start(self.model, settings)
            else:
                self.model = solid.centred(model_mod.load(self.path, params))
        except ModelError as exc:
            raise type(exc)(str(exc).replace(str(self.path), label)) from None

    def solid(self):
        from lipro_core import solid

        with self.solid_lock:
            if self._solid is None:
                self._solid = solid.solid(self.model)
            return self._solid

    def layer(self, k: int):
        """Layer ``k`` planned alone by the technology (kept for the next requests)."""
        self._check(k)
        with self.lock:
            if k in self._plans:
                self._plans.move_to_end(k)
                return self._plans[k]
            plans = self.job.plan(range(k, k + 1))
            try:
                layer = next(iter(plans))
            finally:
                getattr(plans, "close", lambda: None)()
            self._plans[k] = layer
            while len(self._plans) > LAYERS:
                self._plans.popitem(last=False)
            return layer

    def top(self, k: int) -> float:
        return float(self.job.slicer.top(k))

    def section(self, k: int, layer):
        """The Section layer ``k`` was planned from (the plan's own, else sliced)."""
        found = layer.info.get("section")
        return found if found is not None else self.section_only(k)

    def section_only(self, k: int):
        """Layer ``k``'s Section, sliced without planning the layer."""
        self._check(k)
        with self.lock:
            return self.job.slicer.section(k)

    def _check(self, k: int) -> None:
        if self.technology is None:
            raise SettingsError("a layer preview needs a printer (printer=NAME) or tech=TECH")
        if not 0 <= k < self.layer_count:
            raise NotFound(
                f"layer {k}: the model has {self.layer_count} layers (0 to {self.layer_count - 1})"
            )

    def estimate(self) -> dict:
        from lipro_core.technology import Totals

        if self._estimate is None:
            totals = Totals()
            whole = self.technology.start(self.model, self.settings)  # its own Slicer
            for layer in whole.plan(range(self.layer_count)):
                totals.add(layer)
            self._estimate = {
                "layers": self.layer_count,
                **self.technology.summary(totals, self.settings),
            }
        return self._estimate


class Works:
    """The few most recent Works, by (file, modification time, query)."""

    def __init__(self, size: int = CACHE):
        self.size = size
        self._items: OrderedDict[tuple, Work] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, path: Path, query: Query, label: str) -> Work:
        """The Work for this file and query, loaded once: a request that comes while another
        loads the same one waits for it instead of running the script a second time."""
        key = (str(path), path.stat().st_mtime_ns, query)
        with self._lock:
            work = self._items.get(key)
            if work is None:
                work = self._items[key] = Work(path, query)
                while len(self._items) > self.size:
                    self._items.popitem(last=False)
            else:
                self._items.move_to_end(key)
        with work.loading:
            if not work.loaded:
                try:
                    work.load(label)
                except BaseException:
                    with self._lock:
                        if self._items.get(key) is work:
                            del self._items[key]
                    raise
                work.loaded = True
        return work


def _works(request: Request) -> Works:
    state = request.app.state
    if not hasattr(state, "workshop"):
        state.workshop = Works()
    return state.workshop


async def _work(request: Request, need_tech: bool = False) -> Work:
    path = _file(request)
    query = Query.of(request)
    if need_tech and not query.tech:
        raise SettingsError("choose a printer (printer=NAME) or a technology (tech=TECH)")
    label = request.path_params["path"]
    return await run_in_threadpool(_works(request).get, path, query, label)


# --------------------------------------------------------------------------- encodings


def mesh_pack(meshes: list[tuple[Any, int]], info: dict) -> bytes:
    """The binary mesh pack (see the module docstring) of (Mesh, op) pairs."""
    header = dict(info)
    header["meshes"] = [
        {"op": int(op), "vertices": len(m.vertices), "triangles": len(m.faces)} for m, op in meshes
    ]
    header["triangles"] = sum(len(m.faces) for m, _ in meshes)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    parts = [b"LPM1", struct.pack("<I", len(text)), text]
    for m, _ in meshes:
        parts.append(np.ascontiguousarray(m.vertices, dtype="<f4").tobytes())
        parts.append(np.ascontiguousarray(m.faces, dtype="<u4").tobytes())
    return b"".join(parts)


def read_mesh_pack(data: bytes) -> tuple[dict, list[tuple[np.ndarray, np.ndarray]]]:
    """The header and (positions (n, 3), indices (m, 3)) of each mesh of a mesh pack."""
    if data[:4] != b"LPM1":
        raise ValueError("not a LIPRO mesh pack")
    (n,) = struct.unpack("<I", data[4:8])
    header = json.loads(data[8 : 8 + n])
    at, out = 8 + n, []
    for m in header["meshes"]:
        v = np.frombuffer(data, "<f4", m["vertices"] * 3, at).reshape(-1, 3)
        at += v.nbytes
        f = np.frombuffer(data, "<u4", m["triangles"] * 3, at).reshape(-1, 3)
        at += f.nbytes
        out.append((v, f))
    return header, out


def _flat(points: np.ndarray, closed: bool = False) -> list[float]:
    pts = np.asarray(points, dtype=float)[:, :2]
    if closed and len(pts):
        pts = np.vstack([pts, pts[:1]])
    return np.round(pts, 3).ravel().tolist()


def layer_json(work: Work, k: int, paths: bool = True) -> dict:
    """Layer ``k`` for the page: its Section's rings, its tool paths by kind, its bitmap.

    With ``paths=False`` only the Section (sliced alone, without planning the layer: what
    the page draws first while the tool paths are planned).
    """
    if not paths and work.technology.outputs & {"paths"}:
        section = work.section_only(k)
        out = _layer_head(work, k, work.top(k))
        out["section"] = _section_json(section)
        out["paths"] = None
        return out
    layer = work.layer(k)
    out = _layer_head(work, k, layer.z)
    if layer.image is not None:
        out["image"] = {"width": int(layer.image.shape[1]), "height": int(layer.image.shape[0])}
        return out
    out["section"] = _section_json(work.section(k, layer))
    paths_by_kind: dict[str, list] = {}
    for p in layer.paths or ():
        paths_by_kind.setdefault(p.kind, []).append(_flat(p.points, bool(p.closed)))
    out["paths"] = paths_by_kind
    return out


def _layer_head(work: Work, k: int, z: float) -> dict[str, Any]:
    return {
        "index": k,
        "count": work.layer_count,
        "z": round(float(z), 4),
        "technology": work.technology.name,
        "build_volume": np.asarray(work.volume).tolist(),
        "bounds": np.round(np.asarray(work.model.bounds), 3).tolist(),
    }


def _section_json(section) -> dict[str, Any]:
    rings, holes = [], []
    for ex in section.expolygons if section is not None else ():
        rings.append(_flat(ex.contour, True))
        holes.append(False)
        for h in ex.holes:
            rings.append(_flat(h, True))
            holes.append(True)
    area = 0.0 if section is None else round(float(section.area), 3)
    return {"rings": rings, "holes": holes, "area": area}


def png(image: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buf, "PNG", optimize=False)
    return buf.getvalue()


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
            found = model_mod.describe_params(path, dict(query.params))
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
    return JSONResponse(await run_in_threadpool(layer_json, work, k, paths))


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
        data["parameterSets"][name.strip()] = {k: _setting_text(v) for k, v in values.items()}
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
