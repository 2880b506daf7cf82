"""Holes in a mesh's shells: the loops of boundary edges, and faces that close them."""

from __future__ import annotations

import numpy as np

#: faces with twice their area below this times the squared diagonal are degenerate
#: (the same threshold as Mesh.validated)
ZERO_AREA = 2e-12


def boundary_loops(
    f: np.ndarray, label: np.ndarray, once: np.ndarray
) -> list[tuple[int, list[int]]]:
    """(shell, vertex loop) for every closed loop of the edge slots ``once`` (the edges used
    once within their shell, ``shells.once``), in the direction the shell's faces run them.
    Loops through a vertex with two boundary edges leaving it (a pinch) are not followed."""
    if not len(once):
        return []
    tail, head = f.reshape(-1)[once], f[once // 3, (once % 3 + 1) % 3]
    out: dict[tuple[int, int], list[int]] = {}
    for s, a, b in zip(label[once // 3].tolist(), tail.tolist(), head.tolist(), strict=True):
        out.setdefault((s, a), []).append(b)
    loops, done = [], set()
    for (s, a), targets in out.items():
        if (s, a) in done or len(targets) != 1:
            continue
        loop, cur = [a], targets[0]
        while cur != a:
            nxt = out.get((s, cur))
            if nxt is None or len(nxt) != 1 or (s, cur) in done or len(loop) > len(once):
                break
            loop.append(cur)
            cur = nxt[0]
        else:
            done.update((s, x) for x in loop)
            if len(loop) >= 3:
                loops.append((s, loop))
    return loops


def fill(
    v: np.ndarray, loops: list[tuple[int, list[int]]]
) -> tuple[np.ndarray, np.ndarray, list[tuple[int, list[int]]]]:
    """Faces closing each loop (earcut in the loop's best-fit plane), their shells, and
    the loops that were closed (a loop with no area, a slit, is left)."""
    from lipro_core.geometry.sweep import _cap

    faces, labels, filled = [], [], []
    for s, loop in loops:
        idx = np.asarray(loop, dtype=np.int64)
        p = v[idx]
        normal = np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)  # Newell: twice the area
        size = float(np.linalg.norm(normal))
        if size <= ZERO_AREA * float(np.ptp(p, axis=0).max()) ** 2:
            continue
        n = normal / size
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        w = np.cross(n, u)
        ring = np.column_stack([p @ u, p @ w])  # counter-clockwise: (u, w, n) is right-handed
        tri = _cap(ring)
        if not len(tri):
            continue
        faces.append(idx[tri[:, ::-1]])  # the shell runs the loop, the fill runs it back
        labels.append(np.full(len(tri), s, dtype=np.int64))
        filled.append((s, loop))
    if not faces:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64), []
    return np.concatenate(faces), np.concatenate(labels), filled
