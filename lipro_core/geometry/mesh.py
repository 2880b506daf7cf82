"""Triangle meshes: the component solids of a P3D model, plus STL I/O."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from lipro_core.errors import ModelError

#: faces per block where a per-face measure needs the corners' coordinates (bounds the
#: temporary arrays to a few MB however large the mesh)
CHUNK = 1 << 16


class MeshWarning(UserWarning):
    """A mesh was usable but repaired or suspicious (zero-area faces, open edges)."""


@dataclass(frozen=True, eq=False)
class Mesh:
    """An indexed triangle mesh.

    ``vertices`` is an (n, 3) float64 array, ``faces`` an (m, 3) int64 array of
    vertex indices, counter-clockwise seen from outside (outward normals).
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if not np.isfinite(v).all():
            bad = int(np.argwhere(~np.isfinite(v))[0][0])
            raise ModelError(
                f"mesh vertex {bad} has a NaN or infinite coordinate: {v[bad].tolist()}"
            )
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise ModelError(
                f"mesh face index {int(f.max() if f.max() >= len(v) else f.min())} is out of range "
                f"0..{len(v) - 1}"
            )
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    @cached_property
    def loose_shells(self) -> np.ndarray | None:
        """Per face: -1 where a plane cut can trust the winding, else the face's loose shell;
        None when every shell is sealed (``lipro_core.geometry.shells.loose_shells``).

        Computed once per mesh and pickled with it, so a worker process that gets the mesh
        does not pay for it again (on a million-face STL: half a second, 160 MiB at its peak).
        """
        from lipro_core.geometry.shells import loose_shells

        return loose_shells(self.faces)

    # -- construction -----------------------------------------------------
    @classmethod
    def from_triangles(cls, triangles: np.ndarray, decimals: int = 9, source: str = "mesh") -> Mesh:
        """Build a mesh from the paper's triangle-soup form, an (N, 3, 3) array.

        Vertices are merged (see ``merged``) and the result is ``validated``.
        """
        try:
            tri = np.asarray(triangles, dtype=np.float64)
        except (TypeError, ValueError):
            raise ModelError(f"{source}: triangles are not an array of numbers") from None
        if tri.size % 9 or (tri.ndim and tri.shape[-1] != 3):
            raise ModelError(
                f"{source}: triangles of shape {tri.shape} are not valid; expected (N, 3, 3)"
            )
        tri = tri.reshape(-1, 3, 3)
        if not np.isfinite(tri).all():
            bad = int(np.argwhere(~np.isfinite(tri))[0][0])
            raise ModelError(f"{source}: triangle {bad} has a NaN or infinite coordinate")
        mesh = cls(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3)).merged(decimals)
        return mesh._validated(source, dropped=len(tri) - len(mesh.faces))

    def validated(self, source: str = "mesh") -> Mesh:
        """Drop zero-area faces (warning how many) and warn if the mesh is open.

        Warnings are ``MeshWarning`` via ``warnings.warn``; an open mesh is kept (the
        slicer's non-zero rule copes) and the warning gives its boundary-edge count.
        ``load_stl`` and ``from_triangles`` call this; a sweep is closed by construction.
        ``source`` (a file name, a component) starts the messages.
        """
        return self._validated(source, dropped=0)

    def _validated(self, source: str, dropped: int) -> Mesh:
        mesh = self
        if len(self.faces):
            area2 = twice_areas(self.vertices, self.faces)
            diag = float(np.linalg.norm(np.ptp(self.vertices, axis=0))) or 1.0
            keep = area2 > 2e-12 * diag * diag
            if not keep.all():
                mesh = Mesh(self.vertices, self.faces[keep])
            dropped += int((~keep).sum())
        if dropped:
            warnings.warn(f"{source}: dropped {dropped} zero-area faces", MeshWarning, stacklevel=3)
        if not len(mesh.faces):
            raise ModelError(f"{source}: the mesh has no faces with a non-zero area")
        open_edges = mesh.boundary_edges
        if open_edges:
            warnings.warn(
                f"{source}: the mesh is not closed: {open_edges} edges are not shared by exactly "
                "two faces; it is sliced anyway with the non-zero rule",
                MeshWarning,
                stacklevel=3,
            )
        return mesh

    def merged(self, decimals: int = 9) -> Mesh:
        """Merge vertices equal after rounding to ``decimals``; drop degenerate faces."""
        key = np.round(self.vertices, decimals) + 0.0  # +0.0 folds -0.0 into 0.0
        uniq, inverse = _unique_rows(key)
        faces = inverse[self.faces]
        keep = (
            (faces[:, 0] != faces[:, 1])
            & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2])
        )
        return Mesh(uniq, faces[keep])

    # -- properties -------------------------------------------------------
    @property
    def triangles(self) -> np.ndarray:
        """The (m, 3, 3) array of triangle corner coordinates."""
        return self.vertices[self.faces]

    @property
    def volume(self) -> float:
        """Signed volume (positive for a closed, outward-oriented mesh)."""
        v, f = self.vertices, self.faces
        return float(np.einsum("ij,ij->", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])) / 6.0)

    @property
    def area(self) -> float:
        return float(twice_areas(self.vertices, self.faces).sum() / 2)

    @property
    def bounds(self) -> np.ndarray:
        """[[xmin, ymin, zmin], [xmax, ymax, zmax]]."""
        if not len(self.vertices):
            return np.zeros((2, 3))
        return np.array([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def _edge_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """How often each undirected edge occurs, and each directed edge."""
        e = self.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        n = max(len(self.vertices), 1)
        und = np.minimum(e[:, 0], e[:, 1]) * n + np.maximum(e[:, 0], e[:, 1])
        _, counts = np.unique(und, return_counts=True)
        _, dcounts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
        return counts, dcounts

    @property
    def boundary_edges(self) -> int:
        """Number of edges used by fewer or more than two faces."""
        if not len(self.faces):
            return 0
        counts, _ = self._edge_counts()
        return int((counts != 2).sum())

    @property
    def is_closed(self) -> bool:
        """Every edge is shared by exactly two faces, traversed in opposite directions."""
        if not len(self.faces):
            return False
        counts, dcounts = self._edge_counts()
        return bool((counts == 2).all() and (dcounts == 1).all())

    def copy_with(self, vertices: np.ndarray) -> Mesh:
        return Mesh(vertices, self.faces)

    def moved(self, matrix: np.ndarray | None = None, offset: np.ndarray | None = None) -> Mesh:
        """The mesh under ``p -> matrix @ p + offset`` (either may be None), faces turned
        over when the matrix mirrors so normals stay outward. A subclass carrying more
        (``lipro_core.lattices.LatticeMesh``) moves that too."""
        v, f = self.vertices, self.faces
        if matrix is not None:
            matrix = np.asarray(matrix, dtype=np.float64)
            v = v @ matrix.T
            if np.linalg.det(matrix) < 0:
                f = f[:, ::-1]
        if offset is not None:
            v = v + np.asarray(offset, dtype=np.float64)
        return Mesh(v, f)

    def __repr__(self) -> str:
        return f"Mesh({len(self.vertices)} vertices, {len(self.faces)} faces)"

    # -- STL --------------------------------------------------------------
    def save_stl(self, path: str | os.PathLike, ascii: bool = False) -> None:
        """Write the mesh as binary (default) or ASCII STL."""
        from stl import Mode
        from stl import mesh as stl_mesh

        m = stl_mesh.Mesh(np.zeros(len(self.faces), dtype=stl_mesh.Mesh.dtype))
        m.vectors[:] = self.triangles
        m.update_normals()
        m.save(str(path), mode=Mode.ASCII if ascii else Mode.BINARY)


def twice_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Twice the area of each face (the norm of its edges' cross product), ``CHUNK`` faces
    at a time."""
    out = np.empty(len(f))
    for i in range(0, len(f), CHUNK):
        t = v[f[i : i + CHUNK]]
        out[i : i + CHUNK] = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return out


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique rows of a 2D array and the inverse index (faster than np.unique(axis=0))."""
    if not len(a):
        return a, np.zeros(0, dtype=np.int64)
    order = np.lexsort(a.T[::-1])
    rows = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = (rows[1:] != rows[:-1]).any(axis=1)
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return rows[new], inverse


#: A binary STL's triangle record.
_STL_RECORD = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def load_stl(path: str | os.PathLike) -> Mesh:
    """Read a binary or ASCII STL file and repair its mesh (``repaired``)."""
    from stl import mesh as stl_mesh

    p = Path(path)
    if not p.exists():
        raise ModelError(f"{p}: no such file")
    if p.is_dir():
        raise ModelError(f"{p}: is a directory, expected an .stl file")
    size = p.stat().st_size
    if size == 0:
        raise ModelError(f"{p}: the STL file is empty")
    with open(p, "rb") as fh:
        head = fh.read(84)
    if not head.lstrip().lower().startswith(b"solid") and size >= 84:
        n = int(np.frombuffer(head[80:84], dtype="<u4")[0])
        if size != 84 + 50 * n:
            raise ModelError(
                f"{p}: binary STL header says {n} triangles ({84 + 50 * n} bytes) "
                f"but the file has {size} bytes; the file is truncated or corrupt"
            )
        if n == 0:
            raise ModelError(f"{p}: the STL file has no triangles")
        return repaired(_binary_corners(p, n), str(p))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = stl_mesh.Mesh.from_file(str(p), calculate_normals=False)
    except Exception as exc:  # numpy-stl raises a mix of types for broken files
        raise ModelError(f"{p}: not a readable STL file ({exc})") from None
    if len(m.vectors) == 0:
        raise ModelError(f"{p}: the STL file has no triangles")
    return repaired(np.asarray(m.vectors), str(p))


def _binary_corners(path: Path, n: int) -> np.ndarray:
    """The (n, 3, 3) float32 corners of a binary STL's n records, read straight into numpy
    ``CHUNK`` records at a time (the normals and attributes are never all in memory)."""
    corners = np.empty((n, 3, 3), dtype="<f4")
    with open(path, "rb") as fh:
        fh.seek(84)
        for i in range(0, n, CHUNK):
            corners[i : i + CHUNK] = np.fromfile(fh, dtype=_STL_RECORD, count=min(CHUNK, n - i))[
                "corners"
            ]
    return corners


def repaired(triangles: np.ndarray, source: str) -> Mesh:
    """The mesh of an (N, 3, 3) triangle soup from a file (float32 as STL stores it, or
    float64), repaired; one MeshWarning (``source: repaired: ...``) says what was done
    (``lipro_core.geometry.repair``). Once welded, the soup is no longer held here."""
    from lipro_core.geometry.repair import repair_welded, welded

    finite = np.isfinite(triangles.reshape(-1, 9)).all(axis=1)
    if not finite.all():
        bad = int(np.argmin(finite))
        raise ModelError(f"{source}: triangle {bad} has a NaN or infinite coordinate")
    del finite
    mesh = welded(triangles.reshape(-1, 3))
    del triangles  # the caller passes its only reference: the soup is freed here
    fixed, report = repair_welded(mesh)
    if not len(fixed.faces):
        raise ModelError(f"{source}: the mesh has no faces with a non-zero area")
    if report.changed:
        warnings.warn(f"{source}: {report.summary()}", MeshWarning, stacklevel=3)
    return fixed
