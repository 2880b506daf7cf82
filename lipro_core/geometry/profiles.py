"""Planar profiles and guide curves: regular polygons, circles, rectangles, and files.

A profile is an (n, 2) float64 ring, counter-clockwise, not repeated-closed
(last point != first). A guide is an (n, 3) polyline (or an (n, 2) ring in z = 0).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np

from lipro_core.errors import ModelError
from lipro_core.geometry.polygons import signed_area

__all__ = ["Load", "circle", "load", "polygon", "rectangle", "signed_area"]


def polygon(radius: float, n: int, start_angle: float = 0.0) -> np.ndarray:
    """Regular n-gon of circumradius ``radius``, CCW, first vertex at ``start_angle`` degrees."""
    if int(n) != n or n < 3:
        raise ModelError(f"polygon: n={n!r} is not valid; use a whole number of vertices >= 3")
    if not np.isfinite(radius) or radius <= 0:
        raise ModelError(f"polygon: radius={radius!r} is not valid; use a positive number")
    a = np.radians(start_angle) + 2 * np.pi * np.arange(int(n)) / int(n)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


def circle(r: float, n: int = 64) -> np.ndarray:
    """Circle of radius ``r`` as a regular ``n``-gon, CCW, first vertex on +x."""
    return polygon(r, n)


def rectangle(w: float, h: float) -> np.ndarray:
    """Axis-aligned ``w`` x ``h`` rectangle centred on the origin, CCW from (-w/2, -h/2)."""
    if not (np.isfinite(w) and np.isfinite(h)) or w <= 0 or h <= 0:
        raise ModelError(f"rectangle: w={w!r}, h={h!r} are not valid; use positive numbers")
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]], float)


# -- files ----------------------------------------------------------------------------------

_SKIP_MAT = re.compile(r"^__.*__$")


def load(path: str | os.PathLike, name: str | None = None):
    """Read profiles and guide curves from a file.

    Formats: ``.json`` (one array, or an object name -> array), ``.csv``/``.txt``
    (one point ``x y [z]`` per line, separated by spaces, commas or semicolons;
    ``#`` starts a comment), ``.npz`` and MATLAB ``.mat`` (needs scipy).
    With ``name`` the array of that name is returned. Without it a file holding one
    array gives that array, a file holding several gives a tuple of all of them in
    stored order, so the paper's ``p1, p2, p3, g = Load('Compressor.mat')`` works.
    A 2xN or 3xN array (MATLAB's habit, N > 3) is transposed to Nx2 / Nx3.
    """
    p = Path(path)
    if not p.exists():
        raise ModelError(f"{p}: no such file")
    if p.is_dir():
        raise ModelError(f"{p}: is a directory, expected a .json, .csv, .txt, .npz or .mat file")
    suffix = p.suffix.lower()
    readers = {
        ".json": _read_json,
        ".csv": _read_text,
        ".txt": _read_text,
        ".npz": _read_npz,
        ".mat": _read_mat,
    }
    if suffix not in readers:
        raise ModelError(
            f"{p}: unknown profile file type {suffix!r}; use .json, .csv, .txt, .npz or .mat"
        )
    arrays = readers[suffix](p)
    if not arrays:
        raise ModelError(f"{p}: the file holds no arrays")
    arrays = {k: _orient(v) for k, v in arrays.items()}
    if name is not None:
        if name not in arrays:
            raise ModelError(f"{p}: no array named {name!r}; the file has {', '.join(arrays)}")
        return arrays[name]
    values = tuple(arrays.values())
    return values[0] if len(values) == 1 else values


Load = load


def _orient(a: np.ndarray) -> np.ndarray:
    if a.ndim == 2 and a.shape[0] in (2, 3) and a.shape[1] > 3:
        a = a.T
    return np.ascontiguousarray(a, dtype=np.float64)


def _as_array(p: Path, key: str, value) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{p}: array {key!r} is not a numeric array") from None
    if not np.isfinite(a).all():
        raise ModelError(f"{p}: array {key!r} has a NaN or infinite value")
    return a


def _read_json(p: Path) -> dict[str, np.ndarray]:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{p}: not valid JSON ({exc})") from None
    if isinstance(data, dict):
        return {str(k): _as_array(p, str(k), v) for k, v in data.items()}
    return {p.stem: _as_array(p, p.stem, data)}


def _read_text(p: Path) -> dict[str, np.ndarray]:
    rows: list[list[float]] = []
    for lineno, raw in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f for f in re.split(r"[\s,;]+", line) if f]
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if not rows:  # a header line such as "x,y,z"
                continue
            raise ModelError(
                f"{p}, line {lineno}: {raw.strip()!r} is not a list of numbers"
            ) from None
        if len(values) not in (2, 3) or (rows and len(values) != len(rows[0])):
            want = f"{len(rows[0])}" if rows else "2 or 3"
            raise ModelError(
                f"{p}, line {lineno}: expected {want} coordinates (x y [z]), got {len(values)}"
            )
        if not all(np.isfinite(values)):
            raise ModelError(f"{p}, line {lineno}: NaN or infinite coordinate")
        rows.append(values)
    return {p.stem: np.array(rows, dtype=np.float64)} if rows else {}


def _read_npz(p: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(p, allow_pickle=False) as npz:
            return {k: _as_array(p, k, npz[k]) for k in npz.files}
    except (OSError, ValueError) as exc:
        raise ModelError(f"{p}: not a readable .npz file ({exc})") from None


def _read_mat(p: Path) -> dict[str, np.ndarray]:
    try:
        from scipy.io import loadmat
    except ImportError:
        raise ModelError(
            f"{p}: reading MATLAB .mat files needs scipy; install it with "
            "'pip install scipy' (or 'pip install lipro[mat]')"
        ) from None
    try:
        data = loadmat(str(p))
    except NotImplementedError:
        raise ModelError(
            f"{p}: MATLAB v7.3 (HDF5) files are not supported; save with 'save(..., \"-v7\")'"
        ) from None
    except Exception as exc:  # scipy raises a mix of types for broken files
        raise ModelError(f"{p}: not a readable .mat file ({exc})") from None
    return {k: _as_array(p, k, v) for k, v in data.items() if not _SKIP_MAT.match(k)}
