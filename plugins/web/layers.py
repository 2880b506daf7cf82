"""A layer for the web page: its Section's rings and tool paths as JSON, its bitmap as PNG."""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np
from lipro_web.preview import Work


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


def layer_answer(work: Work, k: int, paths: bool = True) -> bytes:
    """``layer_json`` encoded as the page gets it; with ``paths``, kept by the Work for the
    next time (the Section alone is quick to make again)."""
    if not paths:
        return _encode(layer_json(work, k, False))
    return work.answer(("layer", k), lambda: _encode(layer_json(work, k)))


def _encode(data: dict) -> bytes:
    return json.dumps(data, ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode()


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
