"""Closed, outward-oriented test meshes built with numpy only (shared test helper).

Every mesh is a ``lipro_core.geometry.mesh.Mesh`` whose faces are
counter-clockwise seen from outside. Polygonal areas are exact:
a regular n-gon of circumradius r has area ``ngon_area(r, n)``.
"""

from __future__ import annotations

import numpy as np

from lipro_core.geometry.mesh import Mesh


def ngon(r: float, n: int, center=(0.0, 0.0), start_angle: float = 0.0) -> np.ndarray:
    """A regular n-gon ring, counter-clockwise (angle in degrees)."""
    a = np.radians(start_angle) + np.arange(n) * (2 * np.pi / n)
    return np.c_[center[0] + r * np.cos(a), center[1] + r * np.sin(a)]


def ngon_area(r: float, n: int) -> float:
    return 0.5 * n * r * r * np.sin(2 * np.pi / n)


def _walls(base: int, n: int, levels: int) -> np.ndarray:
    """Quads between consecutive rings (indices base + level*n + j), outward for CCW rings."""
    i, j = np.meshgrid(np.arange(levels - 1), np.arange(n), indexing="ij")
    a = base + i * n + j
    b = base + i * n + (j + 1) % n
    c, d = b + n, a + n
    return np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)


def loft(rings, zs) -> Mesh:
    """Stack rings (k, n, 2) at heights zs (increasing); caps are fans from their centroids.

    Topologically closed for any rings; a true solid when each cap is
    star-shaped about its centroid. Self-intersecting rings give a
    self-intersecting (but closed and consistently oriented) mesh.
    """
    rings = np.asarray(rings, dtype=np.float64)
    k, n = rings.shape[:2]
    zs = np.asarray(zs, dtype=np.float64)
    v = np.c_[rings.reshape(-1, 2), np.repeat(zs, n)]
    cb = np.r_[rings[0].mean(axis=0), zs[0]]
    ct = np.r_[rings[-1].mean(axis=0), zs[-1]]
    ib, it = k * n, k * n + 1
    j = np.arange(n)
    bottom = np.c_[np.full(n, ib), (j + 1) % n, j]
    top = np.c_[np.full(n, it), (k - 1) * n + j, (k - 1) * n + (j + 1) % n]
    return Mesh(np.vstack([v, cb, ct]), np.vstack([_walls(0, n, k), bottom, top]))


def prism(ring, z0: float, z1: float) -> Mesh:
    """Extrude a CCW ring from z0 to z1."""
    return loft([ring, ring], [z0, z1])


def box(x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> Mesh:
    return prism(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float), z0, z1)


def cylinder(r: float, h: float, n: int = 32, center=(0.0, 0.0), z0: float = 0.0) -> Mesh:
    """An n-sided prism inscribed in the cylinder of radius r (area ``ngon_area(r, n)``)."""
    return prism(ngon(r, n, center), z0, z0 + h)


def twisted(ring, h: float, twist: float, steps: int) -> Mesh:
    """Extrude a ring about the z axis while rotating it by ``twist`` degrees in total."""
    ring = np.asarray(ring, dtype=np.float64)
    a = np.radians(np.linspace(0.0, twist, steps + 1))
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    rings = np.stack([c * ring[:, 0] - s * ring[:, 1], s * ring[:, 0] + c * ring[:, 1]], -1)
    return loft(rings, np.linspace(0.0, h, steps + 1))


def tube(
    r_out: float,
    r_in: float,
    h: float,
    n: int = 32,
    center=(0.0, 0.0),
    z0: float = 0.0,
    levels: int = 2,
) -> Mesh:
    """A single closed mesh: an n-gon ring of radii r_out > r_in, ``levels`` vertex rows."""
    zs = np.linspace(z0, z0 + h, levels)
    outer, inner = ngon(r_out, n, center), ngon(r_in, n, center)[::-1]  # inner wall faces in
    v = np.vstack([np.c_[np.tile(ring, (levels, 1)), np.repeat(zs, n)] for ring in (outer, inner)])
    io = levels * n  # first inner vertex
    # the reversed inner ring has angle j at index n - 1 - j
    j = np.arange(n)
    o0, o1 = j, (j + 1) % n
    i0, i1 = io + (n - 1 - j) % n, io + (n - 2 - j) % n
    top = (levels - 1) * n
    caps = [
        np.c_[o1, o0, i0],
        np.c_[o1, i0, i1],  # bottom, facing down
        np.c_[top + o0, top + o1, top + i1],
        np.c_[top + o0, top + i1, top + i0],  # top, up
    ]
    return Mesh(v, np.vstack([_walls(0, n, levels), _walls(io, n, levels), *caps]))


def concat(*meshes: Mesh) -> Mesh:
    """All shells in one mesh (overlaps are kept: a self-intersecting mesh)."""
    offs = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.vstack([m.vertices for m in meshes]),
        np.vstack([m.faces + o for m, o in zip(meshes, offs, strict=True)]),
    )


def swap_yz(mesh: Mesh) -> Mesh:
    """Exchange the y and z axes, keeping the faces outward (an odd permutation flips them)."""
    return Mesh(mesh.vertices[:, [0, 2, 1]], mesh.faces[:, ::-1])


def uv_sphere(r: float, segments: int = 36, rings: int = 18, center=(0.0, 0.0, 0.0)) -> Mesh:
    """A UV sphere: ``segments`` around, ``rings`` from pole to pole, a fan at each pole
    (36 x 18 gives 1224 faces). Vertex ``i * segments + j`` is on latitude row i + 1 and
    meridian j; the last two vertices are the north and south poles. Faces come as the
    north fan (``segments``), then per band of quads two triangles per segment (band i
    spans faces ``segments * (1 + 2 i)`` to ``segments * (3 + 2 i)``), then the south fan."""
    theta = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    phi = np.arange(segments) * (2 * np.pi / segments)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    v = np.c_[np.sin(t).ravel() * np.cos(p).ravel(), np.sin(t).ravel() * np.sin(p).ravel()]
    v = np.c_[v, np.cos(t).ravel()]
    v = np.vstack([v, [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]) * r + np.asarray(center, dtype=float)
    north, south = len(v) - 2, len(v) - 1
    j = np.arange(segments)
    jn = (j + 1) % segments
    faces = [np.c_[np.full(segments, north), j, jn]]
    for i in range(rings - 2):
        a, b = i * segments + j, i * segments + jn
        faces += [np.stack([a, a + segments, b + segments], -1), np.stack([a, b + segments, b], -1)]
    last = (rings - 2) * segments
    faces.append(np.c_[np.full(segments, south), last + jn, last + j])
    return Mesh(v, np.vstack(faces))


def reversed_faces(mesh: Mesh, count: int, seed: int = 15) -> Mesh:
    """The mesh with ``count`` faces, chosen at random (seeded), wound the other way."""
    f = mesh.faces.copy()
    pick = np.random.default_rng(seed).choice(len(f), count, replace=False)
    f[pick] = f[pick][:, ::-1]
    return Mesh(mesh.vertices, f)


def without(mesh: Mesh, drop) -> Mesh:
    """The mesh with the faces ``drop`` deleted (a hole)."""
    return Mesh(mesh.vertices, np.delete(mesh.faces, drop, axis=0))


def sphere_patch(segments: int = 36, bands=range(6, 11), meridians=range(4)) -> list[int]:
    """Faces of ``uv_sphere``'s quad ``bands`` at ``meridians``: by default the 40 faces of
    a patch 4 meridians wide and 5 bands high around the equator of the 36 x 18 sphere."""
    return [
        segments * (1 + 2 * i) + k * segments + j for i in bands for j in meridians for k in (0, 1)
    ]


def icosphere(r: float, subdivisions: int = 2, center=(0.0, 0.0, 0.0)) -> Mesh:
    """An icosahedron whose faces are split in four ``subdivisions`` times, the vertices
    pushed onto the sphere: 20 · 4^subdivisions faces (8 gives 1,310,720), outward."""
    g = (1.0 + 5.0**0.5) / 2.0
    v = np.array(
        [(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g),
         (0, -1, -g), (0, 1, -g), (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)],
        dtype=np.float64,
    )  # fmt: skip
    f = np.array(
        [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)],
        dtype=np.int64,
    )  # fmt: skip
    for _ in range(subdivisions):
        e = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        edges, mid = np.unique(e, axis=0, return_inverse=True)
        m = mid.reshape(-1, 3) + len(v)  # midpoints of edges (a, b), (b, c), (c, a)
        v = np.vstack([v, (v[edges[:, 0]] + v[edges[:, 1]]) / 2])
        a, b, c = f.T
        ab, bc, ca = m.T
        f = np.concatenate(
            [np.c_[a, ab, ca], np.c_[ab, b, bc], np.c_[ca, bc, c], np.c_[ab, bc, ca]]
        )
    v = v / np.linalg.norm(v, axis=1)[:, None] * r + np.asarray(center, dtype=float)
    return Mesh(v, f)
