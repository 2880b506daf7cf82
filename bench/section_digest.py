"""A SHA-256 of every Section and Zone of every example, layer by layer (output identity).

    python bench/section_digest.py OUT.json [EXAMPLE ...]   # this checkout's Sections
    python bench/section_digest.py --compare A.json B.json

A speed change to slicing must leave every ring's vertices, their order and the
ExPolygon tree as they were: run it in the old checkout and in the new one (each with
its own interpreter, so each imports its own ``lipro_core``) and compare. Every example is
sliced at three layer rules, in order from layer 0 and again starting at the middle
layer (the workshop's far layer: a first layer cut by a scan, the rest from the table).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: (layer_height, first_layer_height) rules every example is sliced at
RULES = ((0.2, 0.3), (0.1, 0.1), (0.05, 0.05))


def _add(h, a) -> None:
    a = np.ascontiguousarray(a, dtype=np.float64)
    h.update(repr(a.shape).encode())
    h.update(a.tobytes())


def layer_digest(section, zones) -> str:
    """The SHA-256 of one layer: z, tree, every ring's bytes; every Zone's rings and lines."""
    h = hashlib.sha256()
    h.update(repr((section.z, section.index, section.depth, section.parent)).encode())
    for e in section.expolygons:
        _add(h, e.contour)
        h.update(b"holes %d" % len(e.holes))
        for r in e.holes:
            _add(h, r)
    for zn in zones:
        h.update(repr((zn.component, zn.modifier, len(zn.rings), len(zn.lines))).encode())
        for r in (*zn.rings, *zn.lines):
            _add(h, r)
    return h.hexdigest()[:16]


def digests(names: list[str] | None = None) -> dict[str, list[str]]:
    """Per example (all, or those ``names``) and rule (and start), every layer's digest."""
    from lipro_core import model as models
    from lipro_core.slicing import Slicer

    out: dict[str, list[str]] = {}
    for path in sorted(EXAMPLES.glob("*.p3d")):
        if names and path.stem not in names:
            continue
        m = models.load(path, {})
        for lh, flh in RULES:
            s = Slicer(m, lh, flh)
            n = len(s)
            out[f"{path.stem} {lh}/{flh}"] = [
                layer_digest(s.section(k), s.zones(k)) for k in range(n)
            ]
            s = Slicer(m, lh, flh)
            order = [n // 2, *range(n // 2 + 1, n), *range(n // 2)]
            got = {k: layer_digest(s.section(k), s.zones(k)) for k in order}
            out[f"{path.stem} {lh}/{flh} from {n // 2}"] = [got[k] for k in range(n)]
        print(path.stem, file=sys.stderr)
    return out


def compare(a: dict, b: dict) -> int:
    """Print the layers whose digests differ; the number of them."""
    bad = 0
    for key in sorted(b):  # b may cover fewer examples than a
        x, y = a.get(key, []), b.get(key, [])
        diff = [k for k in range(max(len(x), len(y))) if x[k : k + 1] != y[k : k + 1]]
        if diff:
            bad += len(diff)
            print(f"{key}: {len(diff)} of {max(len(x), len(y))} layers differ, first {diff[:5]}")
    total = sum(len(v) for v in b.values())
    print(f"{'identical' if not bad else 'DIFFERENT'}: {total} layers, {bad} differ")
    return bad


def main() -> None:
    if sys.argv[1:2] == ["--compare"]:
        a, b = (json.loads(Path(p).read_text()) for p in sys.argv[2:4])
        sys.exit(1 if compare(a, b) else 0)
    Path(sys.argv[1]).write_text(json.dumps(digests(sys.argv[2:])))


if __name__ == "__main__":
    main()
