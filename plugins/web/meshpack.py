"""The binary mesh pack the web page's 3D view reads (frontend/src/view3d.js).

``b"LPM1"``, a little-endian uint32 length L, L bytes of JSON (``meshes``: one
``{"op", "vertices", "triangles"}`` per mesh, ``bounds``, ``build_volume``, ``triangles``,
``volume``; padded with spaces to a multiple of 4), then per mesh its float32 xyz positions and
uint32 triangle indices.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np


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
