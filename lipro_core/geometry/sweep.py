"""The general sweep (paper, Equation 1): ``s := sweep(Ps, Pe, G, twist, scale)``.

A planar profile travels along a 3D polyline guide, morphing from the start to the
end profile, rolling by ``twist`` degrees and scaling by ``scale`` on the way. The
result is one closed, outward-oriented triangle mesh (see docs/p3d-geometry.md).

Frames. The profile's x, y axes are carried by rotation-minimising frames (the
double-reflection method of Wang et al. 2008, exact for a polyline). The first
frame: a guide along +z maps profile x, y to world x, y (along -z: x to x, y to -y);
any other first direction keeps profile y "up" (world +z made perpendicular to the
guide) and profile x = y x t horizontal, e.g. a guide along +y sends profile x to -x.

Corners. At an interior guide vertex the ring lies in the bisector (mitre) plane:
each straight run keeps the exact profile as its cross-section.
"""

from __future__ import annotations

import math

import numpy as np

from lipro_core.errors import ModelError
from lipro_core.geometry.mesh import Mesh
from lipro_core.geometry.polygons import signed_area
from lipro_core.geometry.profiles import polygon

__all__ = ["initial_frame", "match_profiles", "revolve", "sweep"]

#: Largest roll between two neighbouring rings (degrees) when the profile twists.
MAX_ROLL_STEP = 2.0
#: How far (mm) a twisted sweep's facets may stray from the true twisted surface. A
#: straight profile edge of length L rolled by dphi between two rings bulges by about
#: L * dphi / 4 between its triangles, so twisted profiles get their edges split to
#: TWIST_EDGE mm and the roll step is chosen to keep that bulge under TWIST_TOLERANCE.
TWIST_TOLERANCE = 0.01
TWIST_EDGE = 1.0


def sweep(start_profile, end_profile, guide, twist: float = 0.0, scale=None) -> Mesh:
    """Sweep a profile along ``guide``; return a closed, outward-oriented ``Mesh``.

    ``start_profile``, ``end_profile``: (n, 2) rings (any orientation; made CCW).
    Profiles of different vertex counts are resampled by arc length to a common set
    of points (start points aligned, corners of both kept).
    ``guide``: (n, 3) polyline; first == last closes it into a ring (no caps). An
    (n, 2) array with n >= 3 is a ring in z = 0 (LIPRO's ring convention, so the
    paper's ``path1 = polygon(10, 100)`` revolves the profile).
    ``twist``: total roll in degrees from start to end, spread by arc length.
    ``scale``: a factor, or a list of factors spaced evenly along the guide's arc
    length and interpolated linearly. Self-intersecting results are returned as is.
    """
    a = _profile(start_profile, "start_profile")
    b = _profile(end_profile, "end_profile")
    a, b = match_profiles(a, b)
    pts, closed = _guide(guide)
    twist = _number(twist, "twist")
    knots = _scale(scale)
    if twist:
        a, b = _split_edges(a, b, TWIST_EDGE)

    seg = (np.roll(pts, -1, axis=0) - pts) if closed else np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    tang = seg / seg_len[:, None]
    s_vert = np.concatenate([[0.0], np.cumsum(seg_len)])  # arc length at vertices
    length = float(s_vert[-1])
    u, v, holonomy = _frames(tang, closed)
    roll_total = math.radians(twist) - holonomy  # the closing correction keeps rings matched

    s = _stations(s_vert, closed, roll_total, knots, _roll_step(a, b))
    k = np.clip(np.searchsorted(s_vert, s, side="right") - 1, 0, len(tang) - 1)
    origin = pts[k] + (s - s_vert[k])[:, None] * tang[k]
    mitre_n = _mitre_normals(tang, k, s == s_vert[k], closed)

    w = s / length
    phi = roll_total * w
    sig = (
        np.interp(w, np.linspace(0, 1, len(knots)), knots)
        if len(knots) > 1
        else knots[0] * np.ones_like(w)
    )
    prof = (1 - w)[:, None, None] * a[None] + w[:, None, None] * b[None]  # (R, M, 2)
    c, sn = sig * np.cos(phi), sig * np.sin(phi)
    x = c[:, None] * prof[..., 0] - sn[:, None] * prof[..., 1]
    y = sn[:, None] * prof[..., 0] + c[:, None] * prof[..., 1]
    off = x[..., None] * u[k][:, None, :] + y[..., None] * v[k][:, None, :]
    t_k = tang[k]
    # Project along the run's tangent onto the mitre plane (no-op where n == t).
    lam = np.einsum("rmj,rj->rm", off, mitre_n) / np.einsum("rj,rj->r", t_k, mitre_n)[:, None]
    off -= lam[..., None] * t_k[:, None, :]
    verts = (origin[:, None, :] + off).reshape(-1, 3)

    n_ring, m = len(s), len(a)
    faces = [_bands(n_ring, m, closed)]
    if not closed:
        cap = _cap(a)
        faces += [cap[:, ::-1], _cap(b) + (n_ring - 1) * m]
    return Mesh(verts, np.concatenate(faces))


# -- inputs ----------------------------------------------------------------------------------


def _number(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"sweep: {name}={value!r} is not a number") from None
    if not math.isfinite(x):
        raise ModelError(f"sweep: {name}={value!r} is not valid; use a finite number")
    return x


def _points(value, name: str) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"sweep: {name} is not an array of numbers") from None
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ModelError(f"sweep: {name} has shape {p.shape}; expected (n, 2) or (n, 3) points")
    if not np.isfinite(p).all():
        raise ModelError(f"sweep: {name} has a NaN or infinite coordinate")
    return p


def _dedupe(p: np.ndarray, ring: bool) -> np.ndarray:
    """Drop consecutive repeated points (and, for a ring, a last point equal to the first)."""
    if not len(p):
        return p
    tol = 1e-12 * max(1.0, float(np.abs(p).max()))
    nxt = np.roll(p, -1, axis=0) if ring else p[1:]
    keep = np.linalg.norm(nxt - p[: len(nxt)], axis=1) > tol
    return p[np.append(keep, True)] if not ring else p[keep]


def _profile(value, name: str) -> np.ndarray:
    p = _points(value, name)
    if p.shape[1] != 2:
        raise ModelError(f"sweep: {name} has shape {p.shape}; a profile is an (n, 2) array")
    p = _dedupe(p, ring=True)
    if len(p) < 3:
        raise ModelError(f"sweep: {name} has {len(p)} distinct points; a profile needs at least 3")
    area = signed_area(p)
    if abs(area) <= 1e-12 * float(np.ptp(p, axis=0).max()) ** 2:
        raise ModelError(f"sweep: {name} encloses no area (all its points are on one line)")
    return p if area > 0 else p[np.r_[0, len(p) - 1 : 0 : -1]]  # CCW, same start point


def _guide(value) -> tuple[np.ndarray, bool]:
    g = _points(value, "guide")
    ring2d = g.shape[1] == 2 and len(g) >= 3
    if g.shape[1] == 2:
        g = np.column_stack([g, np.zeros(len(g))])
    closed = ring2d or (
        len(g) >= 3 and np.allclose(g[0], g[-1], rtol=0, atol=1e-9 * max(1.0, np.abs(g).max()))
    )
    g = _dedupe(g, ring=closed)
    if len(g) < (3 if closed else 2):
        raise ModelError(
            f"sweep: the guide has {len(g)} distinct points; it needs at least 2 (3 for a ring)"
        )
    return g, closed


def _scale(value) -> np.ndarray:
    if value is None:
        return np.ones(1)
    try:
        k = np.atleast_1d(np.asarray(value, dtype=np.float64)).ravel()
    except (TypeError, ValueError):
        raise ModelError(f"sweep: scale={value!r} is not a number or a list of numbers") from None
    if not len(k) or not np.isfinite(k).all() or (k <= 0).any():
        raise ModelError(f"sweep: scale={value!r} is not valid; use positive factors")
    return k


def match_profiles(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Give two CCW rings a common vertex count by arc-length resampling.

    Equal counts keep the vertex-to-vertex correspondence. Otherwise both rings are
    sampled at the union of their normalised arc-length vertex parameters, so both
    keep every corner and start at their own vertex 0.
    """
    if len(a) == len(b):
        return a, b
    ta, tb = _arc_params(a), _arc_params(b)
    t = np.sort(np.concatenate([ta, tb]))
    t = t[np.append(True, np.diff(t) > 1e-9)]
    return _resample(a, t), _resample(b, t)


def _arc_params(ring: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
    return np.concatenate([[0.0], np.cumsum(d)[:-1]]) / d.sum()


def _resample(ring: np.ndarray, t: np.ndarray) -> np.ndarray:
    closed = np.vstack([ring, ring[:1]])
    tp = np.append(_arc_params(ring), 1.0)
    return np.column_stack([np.interp(t, tp, closed[:, 0]), np.interp(t, tp, closed[:, 1])])


# -- frames and stations ---------------------------------------------------------------------


def initial_frame(t: np.ndarray) -> np.ndarray:
    """Profile x axis (world) for the first guide direction ``t`` (a unit vector).

    Along +z or -z profile x is world +x. Otherwise profile y is "up" (world +z made
    perpendicular to t) and profile x = y x t is horizontal.
    """
    tx, ty, tz = (float(c) for c in t)
    horiz = math.hypot(tx, ty)
    if horiz < 1e-12:
        return np.array([1.0, 0.0, 0.0])
    return np.array([-ty / horiz, tx / horiz, 0.0])


def _frames(tang: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotation-minimising frames per segment; for a ring also the holonomy angle (rad)."""
    n = len(tang)
    u = np.empty_like(tang)
    cur = initial_frame(tang[0])
    u[0] = cur
    steps = range(1, n + 1) if closed else range(1, n)
    for j in steps:  # one reflection per segment: cheap, sequential by nature
        t0, t1 = tang[j - 1], tang[j % n]
        m = t0 + t1
        mm = float(m @ m)
        if mm > 1e-18:  # reflection 1: in the mitre plane, normal t0 + t1 (takes t0 to -t1)
            cur = cur - (2 * float(m @ cur) / mm) * m
        # reflection 2 (normal t1) leaves a vector normal to t1 alone; only re-orthogonalise
        cur = cur - float(cur @ t1) * t1
        cur /= math.sqrt(float(cur @ cur))
        if j < n:
            u[j] = cur
    v = np.cross(tang, u)
    holonomy = 0.0
    if closed:  # angle from u[0] to the frame transported once round the ring
        holonomy = math.atan2(float(np.cross(u[0], cur) @ tang[0]), float(u[0] @ cur))
    return u, v, holonomy


def _split_edges(a: np.ndarray, b: np.ndarray, longest: float) -> tuple[np.ndarray, np.ndarray]:
    """Split the edges of two matched rings alike so no edge of either is over ``longest``."""
    la = np.linalg.norm(np.roll(a, -1, axis=0) - a, axis=1)
    lb = np.linalg.norm(np.roll(b, -1, axis=0) - b, axis=1)
    parts = np.maximum(1, np.ceil(np.maximum(la, lb) / longest)).astype(int)
    if parts.max() == 1:
        return a, b
    edge = np.repeat(np.arange(len(a)), parts)
    frac = (np.arange(parts.sum()) - np.repeat(np.cumsum(parts) - parts, parts)) / parts[edge]

    def split(r: np.ndarray) -> np.ndarray:
        nxt = np.roll(r, -1, axis=0)
        return r[edge] + frac[:, None] * (nxt[edge] - r[edge])

    return split(a), split(b)


def _roll_step(a: np.ndarray, b: np.ndarray) -> float:
    """Largest roll (radians) between rings that keeps a twisted surface within tolerance."""
    edge = max(np.linalg.norm(np.roll(r, -1, axis=0) - r, axis=1).max() for r in (a, b))
    radius = max(np.linalg.norm(r, axis=1).max() for r in (a, b))
    limits = [math.radians(MAX_ROLL_STEP), 4 * TWIST_TOLERANCE / max(edge, 1e-12)]
    if radius > 0:  # the chord of a point's arc about the guide
        limits.append(math.sqrt(8 * TWIST_TOLERANCE / radius))
    return min(limits)


def _stations(
    s_vert: np.ndarray, closed: bool, roll: float, knots: np.ndarray, step: float
) -> np.ndarray:
    """Arc lengths of the rings: every vertex, twist subdivisions (``step`` radians of roll
    at most between rings) and scale knots."""
    length = s_vert[-1]
    verts = s_vert[:-1] if closed else s_vert
    extra = []
    if roll:
        seg_len = np.diff(s_vert)
        counts = np.maximum(1, np.ceil(abs(roll) * seg_len / length / step)).astype(int)
        frac = np.concatenate([np.arange(1, c) / c for c in counts]) if counts.max() > 1 else []
        owner = np.repeat(np.arange(len(seg_len)), counts - 1)
        extra.append(s_vert[owner] + np.asarray(frac) * seg_len[owner])
    if len(knots) > 2:
        extra.append(np.linspace(0, length, len(knots))[1:-1])
    if not extra:
        return verts
    e = np.sort(np.concatenate(extra))
    tol = 1e-9 * length
    i = np.clip(np.searchsorted(verts, e), 1, len(verts) - 1)
    near = np.minimum(np.abs(e - verts[i - 1]), np.abs(e - verts[i]))
    e = e[near > tol]
    e = e[np.append(True, np.diff(e) > tol)] if len(e) else e
    return np.sort(np.concatenate([verts, e]))


def _mitre_normals(
    tang: np.ndarray, k: np.ndarray, at_vertex: np.ndarray, closed: bool
) -> np.ndarray:
    """Normal of each ring's plane: the bisector at inner vertices, the tangent elsewhere."""
    n = tang[k].copy()
    inner = at_vertex & ((k > 0) | closed)
    m = tang[k[inner] - 1] + tang[k[inner]]  # k - 1 = -1 wraps to the last segment on a ring
    norm = np.linalg.norm(m, axis=1)
    ok = norm > 1e-9  # a full U-turn has no bisector: keep the square cut
    idx = np.flatnonzero(inner)[ok]
    n[idx] = m[ok] / norm[ok, None]
    return n


# -- faces -----------------------------------------------------------------------------------


def _bands(n_ring: int, m: int, closed: bool) -> np.ndarray:
    """Side triangles between consecutive rings, outward for CCW profiles.

    Each quad (a_i, a_i+1, b_i+1, b_i) is split along alternating diagonals in a
    checkerboard, so the first-order volume errors of twisted (non-planar) quads cancel.
    """
    r = np.arange(n_ring if closed else n_ring - 1)[:, None]
    i = np.arange(m)[None, :]
    r1 = (r + 1) % n_ring
    a0, a1 = r * m + i, r * m + (i + 1) % m
    b0, b1 = r1 * m + i, r1 * m + (i + 1) % m
    a0, a1, b0, b1 = np.broadcast_arrays(a0, a1, b0, b1)
    even = ((r + i) % 2 == 0) & np.ones_like(a0, dtype=bool)
    t1 = np.where(even[..., None], np.stack([a0, a1, b1], -1), np.stack([a0, a1, b0], -1))
    t2 = np.where(even[..., None], np.stack([a0, b1, b0], -1), np.stack([a1, b1, b0], -1))
    return np.concatenate([t1.reshape(-1, 3), t2.reshape(-1, 3)])


def _corners(ring: np.ndarray) -> np.ndarray:
    """Indices of the vertices where a ring turns (drops straight-through vertices)."""
    d_in = ring - np.roll(ring, 1, axis=0)
    d_out = np.roll(ring, -1, axis=0) - ring
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    size = np.linalg.norm(d_in, axis=1) * np.linalg.norm(d_out, axis=1)
    straight = (np.abs(cross) <= 1e-9 * size) & ((d_in * d_out).sum(axis=1) > 0)
    keep = np.flatnonzero(~straight)
    return keep if len(keep) >= 3 else np.arange(len(ring))


def _cap(ring: np.ndarray) -> np.ndarray:
    """Triangulate a CCW ring with earcut; triangles CCW, every ring vertex used.

    Earcut works on the ring's corners (it mishandles runs of collinear vertices,
    such as those arc-length resampling inserts); the triangle on each corner-to-corner
    edge that passes straight-through vertices is split into a fan from its third
    vertex, so the cap meets the side wall without T-junctions or zero-area faces.
    """
    import mapbox_earcut

    n = len(ring)
    corners = _corners(ring)
    sub = mapbox_earcut.triangulate_float64(
        ring[corners], np.array([len(corners)], dtype=np.uint32)
    )
    tri = corners[np.asarray(sub, dtype=np.int64).reshape(-1, 3)]
    if not len(tri):
        return tri
    p = ring[tri]
    cross = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (
        p[:, 2, 0] - p[:, 0, 0]
    )
    if cross.sum() < 0:  # earcut's triangles all share one orientation: make it CCW
        tri = tri[:, ::-1]
    used = np.unique(tri)
    if len(used) == n:
        return tri
    tris = tri.tolist()
    owner = {}  # directed edge -> (triangle number, third vertex)
    for k, (a, b, c) in enumerate(tris):
        owner[(a, b)], owner[(b, c)], owner[(c, a)] = (k, c), (k, a), (k, b)
    dead = set()
    for a, b in zip(used.tolist(), np.roll(used, -1).tolist(), strict=True):
        gap = (b - a) % n
        if gap < 2 or (a, b) not in owner:
            continue
        k, c = owner.pop((a, b))  # split that triangle into a fan from its third vertex
        dead.add(k)
        chain = ((a + np.arange(gap + 1)) % n).tolist()
        for p0, p1 in zip(chain[:-1], chain[1:], strict=True):
            tris.append([p0, p1, c])
            j = len(tris) - 1
            owner[(p1, c)], owner[(c, p0)] = (j, p0), (j, p1)
    return np.array([t for k, t in enumerate(tris) if k not in dead], dtype=np.int64)


def revolve(meridian, n: int = 96) -> Mesh:
    """Revolve a closed (r, z) meridian once around the z axis: a lathe, made with ``sweep``.

    ``meridian`` is an (m, 2) ring of radius r >= 0 and height z (mm). The guide is
    the ring ``polygon(10, n)``, on which profile x points to the centre and profile y
    is z; the profile is pre-shrunk by cos(pi / n) so the ring's mitres give exact
    radii at its n corners (docs/p3d-geometry.md, "Revolving").
    """
    m = _points(meridian, "meridian")
    if m.shape[1] != 2 or len(m) < 3:
        raise ModelError(f"meridian: expected an (m, 2) ring of (r, z) points, got shape {m.shape}")
    if (m[:, 0] < 0).any():
        raise ModelError(f"meridian: radius {m[:, 0].min():g} is negative; r must be >= 0")
    n = int(n)
    if n < 3:
        raise ModelError(f"revolve: n = {n}; the ring needs at least 3 sides")
    profile = np.column_stack([(10.0 - m[:, 0]) * math.cos(math.pi / n), m[:, 1]])
    return _poles(sweep(profile, profile, polygon(10.0, n)))


def _poles(mesh: Mesh) -> Mesh:
    """The sweep of a meridian that touches the axis, with each ring of coincident vertices
    on the axis made one vertex (exactly on it) and the faces that collapse dropped: a pole
    closed by a fan, and a closed 2-manifold without zero-area faces."""
    v, f = mesh.vertices, mesh.faces
    size = max(1.0, float(np.abs(v).max()))
    on = np.flatnonzero(np.hypot(v[:, 0], v[:, 1]) <= 1e-9 * size)
    if not len(on):
        return mesh
    _, first, inverse = np.unique(
        np.round(v[on, 2] / (1e-9 * size)), return_index=True, return_inverse=True
    )
    index = np.arange(len(v))
    index[on] = on[first][inverse.reshape(-1)]
    v = v.copy()
    v[on, :2] = 0.0
    f = index[f]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    used, faces = np.unique(f, return_inverse=True)
    return Mesh(v[used], faces.reshape(-1, 3))
