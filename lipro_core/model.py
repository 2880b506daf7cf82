"""Models: a P3D script (or an STL file) → Model of Components; parameters (the "mask").

A ``.p3d`` file is a Python script that fills the reserved lists ``PL`` (meshes)
and ``OL`` (operations: 1 union, -1 difference, 2 intersection), optionally
``SL`` (one dict of settings, or None, per component), or defines
``MODEL = Model([...])``. ``load()`` runs it in a child process
(lipro_core.sandbox) with a time and a memory limit, and validates the result
before anything is sliced. ``param()`` declares a parameter a user may
override with ``-D name=value``. See docs/p3d-models.md.
"""

from __future__ import annotations

import builtins
import difflib
import math
import os
import sys
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from lipro_core import sandbox
from lipro_core.errors import ModelError, SettingsError
from lipro_core.geometry.mesh import Mesh, load_stl
from lipro_core.section import DIFFERENCE, INTERSECTION, OPS, UNION

DEFAULT_TIMEOUT = 30.0  # seconds; environment variable LIPRO_P3D_TIMEOUT
DEFAULT_MEMORY_MB = 2048.0  # MiB; environment variable LIPRO_P3D_MEMORY_MB (0 = no limit)
SUFFIXES = (".p3d", ".stl")
_OPS_TEXT = "1 (union), -1 (difference) or 2 (intersection)"
_SETTING_TYPES = (bool, int, float, str, list, tuple)


class ParamError(ModelError):
    """A ``-D name=value`` override that the model's parameters do not accept."""


# --------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class Component:
    """One solid of a model: its mesh, its Boolean operation, its own settings."""

    mesh: Mesh
    op: int = UNION
    settings: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Param:
    """A declared model parameter: type "int", "float", "bool" or "str"; ``value`` is used."""

    name: str
    type: str
    default: Any
    value: Any
    minimum: float | int | None = None
    maximum: float | int | None = None
    choices: tuple | None = None
    help: str = ""

    def range_text(self) -> str:
        """What values are valid, e.g. ``an int from 3 to 24``."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type == "bool":
            return "true or false"
        kind = {"int": "an int", "float": "a number", "str": "a string"}[self.type]
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None:
            return f"{kind} from {lo:g} to {hi:g}"
        if lo is not None:
            return f"{kind} >= {lo:g}"
        if hi is not None:
            return f"{kind} <= {hi:g}"
        return kind

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (for ``lipro params --json``)."""
        return {
            "name": self.name,
            "type": self.type,
            "default": self.default,
            "value": self.value,
            "minimum": self.minimum,
            "maximum": self.maximum,
            "choices": list(self.choices) if self.choices is not None else None,
            "help": self.help,
        }


@dataclass(frozen=True, eq=False)
class Model:
    """Components in PL order, the parameters used, and the file they came from."""

    components: tuple[Component, ...]
    params: dict[str, Param] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "components", tuple(self.components))
        object.__setattr__(self, "params", dict(self.params))

    @property
    def meshes(self) -> list[Mesh]:
        """The paper's PL."""
        return [c.mesh for c in self.components]

    @property
    def ops(self) -> list[int]:
        """The paper's OL."""
        return [c.op for c in self.components]

    @property
    def bounds(self) -> np.ndarray:
        """[[xmin, ymin, zmin], [xmax, ymax, zmax]] of the part (a box that contains it).

        Unions grow the box, intersections clip it, differences leave it alone.
        """
        lo = hi = None
        for c in self.components:
            b = c.mesh.bounds
            if c.op == UNION:
                lo = b[0] if lo is None else np.minimum(lo, b[0])
                hi = b[1] if hi is None else np.maximum(hi, b[1])
            elif c.op == INTERSECTION and lo is not None:
                lo, hi = np.maximum(lo, b[0]), np.minimum(hi, b[1])
                hi = np.maximum(hi, lo)  # an empty intersection: a zero-size box
        if lo is None:
            return np.zeros((2, 3))
        return np.array([lo, hi], dtype=np.float64)

    def translated(self, dx: float, dy: float, dz: float) -> Model:
        """The same model moved by (dx, dy, dz)."""
        d = np.array([dx, dy, dz], dtype=np.float64)
        comps = tuple(
            replace(c, mesh=Mesh(c.mesh.vertices + d, c.mesh.faces)) for c in self.components
        )
        return Model(comps, self.params, self.source)

    def check_settings(self, known: Iterable[str] | Mapping[str, Any]) -> None:
        """Raise SettingsError for a per-component setting that is not in ``known``.

        ``known`` is a set of setting names, or a Schema (name → Setting), in which
        case each value is also checked against its Setting.
        """
        names = set(known)
        for i, c in enumerate(self.components):
            for key, value in c.settings.items():
                where = f"{self.source or 'model'}: component {i}"
                if key not in names:
                    close = difflib.get_close_matches(key, names, n=1)
                    hint = f"; did you mean {close[0]!r}?" if close else ""
                    raise SettingsError(
                        f"{where} has the unknown setting {key!r}{hint} (see `lipro settings`)"
                    )
                if isinstance(known, Mapping) and hasattr(known[key], "check"):
                    known[key].check(value, where)


# --------------------------------------------------------------------------- parameters


class _ParamContext:
    """The overrides for, and the parameters declared by, the script being run."""

    def __init__(self, overrides: Mapping[str, Any]):
        self.overrides = dict(overrides)
        self.declared: dict[str, Param] = {}


_context: _ParamContext | None = None


def _declare(name, default, minimum, maximum, choices, help_text) -> Param:
    """Check a param() declaration; raise ModelError (the script's mistake)."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ModelError(f"param({name!r}): the name must be an identifier such as 'height'")
    if isinstance(default, (bool, np.bool_)):
        kind, default = "bool", bool(default)
    elif isinstance(default, (int, np.integer)):
        kind, default = "int", int(default)
    elif isinstance(default, (float, np.floating)) and math.isfinite(default):
        kind, default = "float", float(default)
    elif isinstance(default, str):
        kind = "str"
    else:
        raise ModelError(
            f"param({name!r}): the default {default!r} must be an int, a finite float, "
            f"a bool or a str"
        )
    for label, bound in (("min", minimum), ("max", maximum)):
        if bound is not None and (
            kind not in ("int", "float")
            or not isinstance(bound, (int, float, np.integer, np.floating))
            or isinstance(bound, bool)
        ):
            raise ModelError(
                f"param({name!r}): {label}={bound!r} needs a numeric default and bound"
            )
    if minimum is not None and maximum is not None and minimum > maximum:
        raise ModelError(f"param({name!r}): min={minimum!r} is larger than max={maximum!r}")
    if choices is not None:
        choices = tuple(choices)
        if not choices or not all(_type_ok(kind, c) for c in choices):
            raise ModelError(f"param({name!r}): choices must be a non-empty list of {kind} values")
    p = Param(
        name, kind, default, default, _bound(minimum), _bound(maximum), choices, str(help_text)
    )
    if not _in_range(p, default):
        raise ModelError(f"param({name!r}): the default {default!r} is not {p.range_text()}")
    return p


def _bound(b: Any) -> float | int | None:
    """A min/max as a plain int when it is whole (so ``lipro params --json`` shows 3, not 3.0)."""
    if b is None:
        return None
    b = float(b)
    return int(b) if b.is_integer() else b


def _type_ok(kind: str, value: Any) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "str":
        return isinstance(value, str)
    if isinstance(value, bool):
        return False
    return isinstance(value, int) if kind == "int" else isinstance(value, (int, float))


def _in_range(p: Param, value: Any) -> bool:
    if p.choices is not None:
        return value in p.choices
    return not (
        (p.minimum is not None and value < p.minimum)
        or (p.maximum is not None and value > p.maximum)
    )


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _coerce(p: Param, raw: Any) -> Any:
    """The override ``raw`` (a string from -D, or a Python value) as a value of ``p``."""
    flag = f"-D {p.name}={raw}"
    value = raw
    if isinstance(raw, str) and p.type != "str":
        text = raw.strip().lower()
        try:
            if p.type == "bool":
                if text not in _TRUE + _FALSE:
                    raise ValueError
                value = text in _TRUE
            else:
                value = int(text) if p.type == "int" else float(text)
                if not math.isfinite(value):
                    raise ValueError
        except ValueError:
            raise ParamError(
                f"{flag}: {raw!r} is not a valid {p.type}; parameter {p.name!r} must be "
                f"{p.range_text()}"
            ) from None
    elif not _type_ok(p.type, raw):
        raise ParamError(
            f"{flag}: {raw!r} has type {type(raw).__name__}; parameter {p.name!r} must be "
            f"{p.range_text()}"
        )
    if p.type == "float":
        value = float(value)
    if not _in_range(p, value):
        why = "is not allowed" if p.choices is not None else "is out of range"
        raise ParamError(f"{flag}: {value!r} {why}; parameter {p.name!r} must be {p.range_text()}")
    return value


def param(name, default, min=None, max=None, choices=None, help=""):  # noqa: A002
    """Declare a model parameter and return the value to use.

    That is the ``-D name=value`` override when ``lipro`` runs the script with
    one (parsed to the default's type: int, float, bool or str, and checked
    against ``min``/``max``/``choices``), else ``default``.
    """
    p = _declare(name, default, min, max, choices, help)
    ctx = _context
    if ctx is None:
        return p.default
    if name in ctx.declared:
        old = ctx.declared[name]
        if replace(old, value=p.value) != p:
            raise ModelError(f"param({name!r}) is declared twice with different defaults or ranges")
        return old.value
    if name in ctx.overrides:
        p = replace(p, value=_coerce(p, ctx.overrides[name]))
    ctx.declared[name] = p
    return p.value


def parse_overrides(params: Mapping[str, Any] | Iterable[str] | str | None) -> dict[str, Any]:
    """``["height=20", ...]`` (the CLI's -D values) or a mapping → {name: value}."""
    if params is None:
        return {}
    if isinstance(params, Mapping):
        return dict(params)
    out: dict[str, Any] = {}
    for item in [params] if isinstance(params, str) else params:
        name, sep, value = str(item).partition("=")
        name = name.strip()
        if not sep or not name:
            raise ParamError(f"-D {item!r}: expected name=value, for example -D height=20")
        out[name] = value.strip()
    return out


def _check_unknown(overrides: Mapping[str, Any], declared: Mapping[str, Param], label: str) -> None:
    for name in overrides:
        if name not in declared:
            close = difflib.get_close_matches(name, declared, n=1)
            if close:
                hint = f"; did you mean {close[0]!r}?"
            elif declared:
                hint = "; its parameters are " + ", ".join(declared)
            else:
                hint = "; it declares none"
            raise ParamError(
                f"-D {name}={overrides[name]}: {label} has no parameter {name!r}{hint} "
                f"(see `lipro params {label}`)"
            )


# --------------------------------------------------------------------------- the child


def _script_line(tb, filename: str) -> int | None:
    """The line of the deepest traceback frame that is in the script itself."""
    line = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == filename:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


def _first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else ""


def _run_script(path: str, label: str, overrides: dict, validate: bool, memory_mb: float) -> tuple:
    """Child side: ``_script``'s result plus the warnings the script raised, as
    (text, category) pairs for the parent to raise again (``MeshWarning`` of a repaired
    ``load_stl``, the script's own ``warnings.warn``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = _script(path, label, overrides, validate, memory_mb)
    own = [
        (str(w.message), w.category if w.category.__module__.startswith("lipro_") else UserWarning)
        for w in caught
        if issubclass(w.category, UserWarning)
    ]
    return (*result, own)


def _script(path: str, label: str, overrides: dict, validate: bool, memory_mb: float) -> tuple:
    """Execute the script; return ("ok", components, params) or ("error", kind, msg, tb)."""
    global _context
    import traceback

    import lipro_core

    sys.modules.setdefault("LIPRO", lipro_core)  # the paper's `from LIPRO import *`
    script = str(Path(path).resolve())
    folder = os.path.dirname(script)
    os.chdir(folder)  # Load('data.mat') finds files next to the script
    sys.path.insert(0, folder)
    sys.argv = [script]
    _context = _ParamContext(overrides)
    try:
        code = compile(Path(script).read_bytes(), script, "exec", dont_inherit=True)
    except SyntaxError as exc:
        where = f", line {exc.lineno}" if exc.lineno else ""
        return ("error", "model", f"{label}{where}: {type(exc).__name__}: {exc.msg}", "")
    except ValueError as exc:  # e.g. null bytes
        return ("error", "model", f"{label}: not a Python script ({exc})", "")
    env: dict[str, Any] = {"__name__": "__lipro__", "__file__": script, "__builtins__": builtins}
    try:
        exec(code, env)
    except BaseException as exc:  # noqa: BLE001 - the script's failure becomes one message
        line = _script_line(exc.__traceback__, script)
        where = f"{label}, line {line}" if line else label
        tb = traceback.format_exc()
        if isinstance(exc, SystemExit) and exc.code in (None, 0):
            pass  # exit() / sys.exit(0): the script ended early; use what it built
        elif isinstance(exc, SystemExit):
            return ("error", "model", f"{where}: the script called sys.exit({exc.code!r})", tb)
        elif isinstance(exc, ParamError):
            return ("error", "param", str(exc), tb)
        elif isinstance(exc, MemoryError):
            return ("error", "model", f"{where}: {_memory_text(memory_mb)}", tb)
        elif isinstance(exc, ModelError):
            return ("error", "model", f"{where}: {_first_line(str(exc))}", tb)
        else:
            msg = ": ".join(filter(None, (type(exc).__name__, _first_line(str(exc)))))
            return ("error", "model", f"{where}: {msg}", tb)
    params = list(_context.declared.values())
    if not validate:
        return ("ok", [], params)
    try:
        return ("ok", _collect(env, label), params)
    except ModelError as exc:
        return ("error", "model", str(exc), "")


def _collect(env: Mapping[str, Any], label: str) -> list[tuple]:
    """The script's components as (vertices, faces, op, settings), validated."""
    has = {k: k in env for k in ("PL", "OL", "MODEL")}
    if has["MODEL"]:
        if has["PL"] or has["OL"]:
            raise ModelError(
                f"{label}: the script defines both MODEL and PL/OL; use one of the two"
            )
        model = env["MODEL"]
        if not isinstance(model, Model):
            raise ModelError(
                f"{label}: MODEL has type {type(model).__name__}, "
                f"expected Model([Component(mesh, op), ...])"
            )
        for i, c in enumerate(model.components):
            if not isinstance(c, Component):
                raise ModelError(
                    f"{label}: MODEL.components[{i}] has type {type(c).__name__}, "
                    f"expected a Component"
                )
        items = [(c.mesh, c.op, c.settings) for c in model.components]
        names = tuple(f"MODEL.components[{{}}].{a}" for a in ("mesh", "op", "settings"))
        what = "MODEL has no components"
    else:
        if not has["PL"] and not has["OL"]:
            raise ModelError(
                f"{label}: the script defines neither PL and OL nor MODEL; fill PL with meshes and "
                f"OL with one operation per mesh: {_OPS_TEXT}"
            )
        if not has["OL"]:
            raise ModelError(
                f"{label}: the script defines PL but not OL; OL needs one operation "
                f"per mesh in PL: {_OPS_TEXT}"
            )
        if not has["PL"]:
            raise ModelError(f"{label}: the script defines OL but not PL, the list of meshes")
        lists = {"PL": env["PL"], "OL": env["OL"]}
        if env.get("SL") is not None:
            lists["SL"] = env["SL"]
        for key, value in lists.items():
            if not isinstance(value, (list, tuple)):
                raise ModelError(f"{label}: {key} has type {type(value).__name__}, expected a list")
        pl, ol = lists["PL"], lists["OL"]
        if len(pl) != len(ol):
            raise ModelError(
                f"{label}: PL has {_count(pl, 'mesh', 'meshes')} but OL has "
                f"{_count(ol, 'operation')}; they must have the same length"
            )
        sl = lists.get("SL", [None] * len(pl))
        if len(sl) != len(pl):
            raise ModelError(
                f"{label}: SL has {_count(sl, 'entry', 'entries')} but PL has "
                f"{_count(pl, 'mesh', 'meshes')}; give one dict (or None) per mesh"
            )
        items = list(zip(pl, ol, sl, strict=True))
        names = ("PL[{}]", "OL[{}]", "SL[{}]")
        what = "PL is empty"
    if not items:
        raise ModelError(f"{label}: the model is empty ({what}); add at least one mesh")
    out = []
    for i, (mesh, op, settings) in enumerate(items):
        mesh_n, op_n, set_n = (n.format(i) for n in names)
        if isinstance(op, bool) or not isinstance(op, (int, np.integer)) or int(op) not in OPS:
            raise ModelError(f"{label}: {op_n} is {op!r}, not an operation; use {_OPS_TEXT}")
        if not isinstance(mesh, Mesh):
            raise ModelError(
                f"{label}: {mesh_n} has type {type(mesh).__name__}, not Mesh; make components with "
                f"sweep(), Mesh(vertices, faces) or Mesh.from_triangles(triangles)"
            )
        finite = np.isfinite(mesh.vertices).all(axis=1)
        if not finite.all():
            k = int(np.flatnonzero(~finite)[0])
            raise ModelError(
                f"{label}: {mesh_n} has a NaN or infinite coordinate at vertex {k} "
                f"{mesh.vertices[k].tolist()}"
            )
        if len(mesh.faces) == 0:
            raise ModelError(f"{label}: {mesh_n} is a mesh with no triangles")
        settings = _check_component_settings(settings, set_n, label)
        out.append((mesh.vertices, mesh.faces, int(op), settings))
    if out[0][2] != UNION:
        raise ModelError(
            f"{label}: {names[1].format(0)} is {out[0][2]} ({OPS[out[0][2]]}), but the first "
            f"operation must be 1 (union): there is nothing yet to subtract from or intersect with"
        )
    return out


def _count(items: Any, one: str, many: str = "") -> str:
    n = len(items)
    return f"{n} {one if n == 1 else many or one + 's'}"


def _check_component_settings(settings: Any, name: str, label: str) -> dict:
    if settings is None:
        return {}
    if not isinstance(settings, Mapping):
        raise ModelError(
            f"{label}: {name} has type {type(settings).__name__}, "
            f"expected a dict of settings or None"
        )
    for key, value in settings.items():
        if not isinstance(key, str):
            raise ModelError(f"{label}: {name} has the key {key!r}; setting names are strings")
        if not isinstance(value, _SETTING_TYPES):
            raise ModelError(
                f"{label}: {name}[{key!r}] has type {type(value).__name__}; setting values are "
                f"numbers, booleans, strings or lists"
            )
    return {k: list(v) if isinstance(v, tuple) else v for k, v in settings.items()}


# --------------------------------------------------------------------------- loading


def _limits(timeout: float | None, memory_mb: float | None) -> tuple[float, float]:
    def pick(value, env, default, what, allow_zero):
        if value is None:
            text = os.environ.get(env, "").strip()
            if not text:
                return default
            try:
                value = float(text)
            except ValueError:
                raise ModelError(f"{env}={text!r} is not a number of {what}") from None
        if not (math.isfinite(value) and (value > 0 or (allow_zero and value == 0))):
            raise ModelError(f"the {what} limit {value!r} must be a positive number")
        return float(value)

    return (
        pick(timeout, "LIPRO_P3D_TIMEOUT", DEFAULT_TIMEOUT, "seconds", False),
        pick(memory_mb, "LIPRO_P3D_MEMORY_MB", DEFAULT_MEMORY_MB, "MiB", True),
    )


def _memory_text(memory_mb: float) -> str:
    return (
        f"the script ran out of memory (limit {memory_mb:g} MiB); make the model smaller "
        f"or allow more with LIPRO_P3D_MEMORY_MB=MiB (0 = no limit)"
    )


def _checked_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise ModelError(f"{p}: no such file")
    if p.is_dir():
        raise ModelError(f"{p}: is a directory, expected a .p3d script or an .stl file")
    if p.suffix.lower() not in SUFFIXES:
        raise ModelError(
            f"{p}: unknown model type {p.suffix or '(no extension)'!r}; "
            f"expected a .p3d script or an .stl file"
        )
    return p


def _execute(p: Path, overrides: dict, timeout, memory_mb, validate: bool) -> tuple[list, list]:
    label = str(p)
    seconds, mib = _limits(timeout, memory_mb)
    try:
        result = sandbox.run_in_child(
            _run_script, (str(p), label, overrides, validate, mib), timeout=seconds, memory_mb=mib
        )
    except sandbox.ChildTimeout:
        raise ModelError(
            f"{label}: the script did not finish within {seconds:g} s; if it is just slow, "
            f"allow more time with LIPRO_P3D_TIMEOUT=SECONDS"
        ) from None
    except sandbox.ChildOutOfMemory:
        raise ModelError(f"{label}: {_memory_text(mib)}") from None
    except sandbox.ChildCrashed as exc:
        raise ModelError(
            f"{label}: the script's process {sandbox.describe_exit(exc.exitcode)} "
            f"before it returned a model"
        ) from None
    except sandbox.ChildRaised as exc:
        message = f"{exc.type_name}: {_first_line(exc.message)}"
        raise ModelError(f"{label}: loading failed: {message}") from None
    for text, category in result[-1]:
        warnings.warn(text, category, stacklevel=3)
    if result[0] == "error":
        _, kind, message, tb, _ = result
        error = (ParamError if kind == "param" else ModelError)(message)
        error.script_traceback = tb  # for --debug
        raise error
    return result[1], result[2]


def load(
    path: str | os.PathLike,
    params: Mapping[str, Any] | Iterable[str] | None = None,
    *,
    timeout: float | None = None,
    memory_mb: float | None = None,
) -> Model:
    """Load a ``.p3d`` script (run in a child process) or an ``.stl`` file as a Model.

    ``params`` overrides declared parameters: ``{"height": 20}`` or the CLI's
    ``["height=20"]``. ``timeout`` (seconds, default 30) and ``memory_mb``
    (MiB the script may allocate, default 2048, 0 = no limit) default to the
    environment variables LIPRO_P3D_TIMEOUT and LIPRO_P3D_MEMORY_MB.
    Raises ModelError (ParamError for a bad override) with one clear sentence.
    """
    p = _checked_path(path)
    overrides = parse_overrides(params)
    if p.suffix.lower() == ".stl":
        _check_unknown(overrides, {}, str(p))
        try:
            mesh = load_stl(p)
        except ModelError as exc:
            if str(exc).startswith(str(p)):
                raise
            raise ModelError(f"{p}: {exc}") from None
        return Model((Component(mesh, UNION, {}),), {}, str(p))
    items, declared = _execute(p, overrides, timeout, memory_mb, validate=True)
    by_name = {q.name: q for q in declared}
    _check_unknown(overrides, by_name, str(p))
    comps = tuple(Component(Mesh(v, f), op, s) for v, f, op, s in items)
    return Model(comps, by_name, str(p))


def describe_params(
    path: str | os.PathLike,
    params: Mapping[str, Any] | Iterable[str] | None = None,
    *,
    timeout: float | None = None,
    memory_mb: float | None = None,
) -> list[Param]:
    """The parameters a model declares, in declaration order (runs the script)."""
    p = _checked_path(path)
    overrides = parse_overrides(params)
    if p.suffix.lower() == ".stl":
        _check_unknown(overrides, {}, str(p))
        return []
    _, declared = _execute(p, overrides, timeout, memory_mb, validate=False)
    _check_unknown(overrides, {q.name: q for q in declared}, str(p))
    return declared


__all__ = [
    "DIFFERENCE",
    "INTERSECTION",
    "UNION",
    "Component",
    "Model",
    "Param",
    "ParamError",
    "describe_params",
    "load",
    "param",
    "parse_overrides",
]
