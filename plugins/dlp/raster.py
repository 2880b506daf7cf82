"""Section -> projector bitmap by exact pixel-centre scan conversion (non-zero rule).

Pixel/mm convention (docs/dlp.md, docs/img/dlp-pixels.png), for the landscape image of
``resolution_y`` rows (H) by ``resolution_x`` columns (W), before ``mirror_*``/``rotate``:
pixel (i, j) — row i from the top, column j from the left — has its centre at

    x = (j + 0.5) * pixel_size,   y = (H - i - 0.5) * pixel_size

so the image is the top view of the build plate with y up. A pixel is lit when its centre
lies inside the section; a centre exactly on an edge is lit on left/top edges and dark on
right/bottom ones (of the final image), so two abutting parts never share or miss a pixel.
"""

from __future__ import annotations

import numpy as np

from lipro_core.errors import SettingsError
from lipro_core.section import Section
from lipro_core.settings import Settings


def section_edges(section: Section) -> np.ndarray:
    """All ring edges of a Section as an (m, 4) array of x0, y0, x1, y1 in mm."""
    rings = [r for ep in section.expolygons for r in (ep.contour, *ep.holes) if len(r) >= 3]
    if not rings:
        return np.empty((0, 4))
    pts = np.concatenate(rings).astype(np.float64, copy=False)
    lens = np.fromiter((len(r) for r in rings), np.int64, len(rings))
    ends = np.cumsum(lens)
    nxt = np.arange(1, len(pts) + 1)
    nxt[ends - 1] = ends - lens
    return np.hstack([pts, pts[nxt]])


def crossings(u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray, rows: int):
    """Where edges (pixel units: u across, v down) cross the row centre lines v = i + 0.5.

    Returns (i, x, d): row index, u of the crossing, and +1/-1 for a downward/upward edge.
    A row centre at the edge's smaller v counts, at its larger v not (half-open).
    """
    vmin, vmax = np.minimum(v0, v1), np.maximum(v0, v1)
    i_lo = np.clip(np.ceil(vmin - 0.5), 0, rows).astype(np.int64)
    i_hi = np.clip(np.ceil(vmax - 0.5), 0, rows).astype(np.int64)
    n = i_hi - i_lo
    keep = n > 0
    u0, v0, u1, v1, i_lo, n = u0[keep], v0[keep], u1[keep], v1[keep], i_lo[keep], n[keep]
    edge = np.repeat(np.arange(len(n)), n)
    first = np.cumsum(n) - n
    i = i_lo[edge] + (np.arange(len(edge)) - first[edge])
    slope = (u1 - u0) / (v1 - v0)
    x = u0[edge] + (i + 0.5 - v0[edge]) * slope[edge]
    d = np.where(v1 > v0, 1, -1).astype(np.int16)[edge]
    return i, x, d


def winding_block(
    u0: np.ndarray, v0: np.ndarray, u1: np.ndarray, v1: np.ndarray, rows: int, cols: int
):
    """Pixels of a rows×cols grid (centres at integer + 0.5) whose centre has non-zero winding.

    Returns ``(r0, c0, mask)``: the boolean ``mask`` covers rows r0.. and columns c0.. (its
    bounding block), or None if nothing is lit.

    Each crossing adds ±1 at the first pixel whose centre is right of it; the winding of a
    pixel is the running sum along its row. Every row's crossings sum to zero (rings are
    closed), so the running sum over the whole block read row after row is the same, and it
    only changes at crossings: the crossings are sorted by their position in the block and
    the mask is written as runs between them (np.repeat), not summed pixel by pixel.
    """
    i, x, d = crossings(u0, v0, u1, v1, rows)
    if not len(i):
        return None
    j = np.clip(np.ceil(x - 0.5), 0, cols).astype(np.int64)
    r0, c0 = int(i.min()), int(j.min())
    h, w = int(i.max()) + 1 - r0, int(j.max()) + 1 - c0  # w includes the column past the edge
    at = (i - r0) * w + (j - c0)
    order = np.argsort(at)
    at = at[order]
    lit = np.cumsum(d[order]) != 0  # winding from this crossing to the next one
    mask = np.zeros(h * w, bool)
    mask[at[0] :] = np.repeat(lit, np.diff(at, append=h * w))
    return r0, c0, mask.reshape(h, w)[:, :-1]


def coverage_block(
    u0: np.ndarray,
    v0: np.ndarray,
    u1: np.ndarray,
    v1: np.ndarray,
    rows: int,
    cols: int,
    samples: int,
):
    """Area coverage 0..1 of each pixel: ``samples`` sub-rows per pixel row, exact along a row.

    ``v`` is in sub-row units (pixel v times ``samples``). Along each sub-row the covered
    length of every pixel is exact: a crossing at u adds ``1 - frac(u)`` to the pixel it
    falls in and ``frac(u)`` to the next, and a running sum along the row integrates them.
    The sub-rows of a pixel row share one accumulator (the running sum is linear), so the
    cost is that of the binary image plus the extra crossings. Assumes the winding is 0 or
    ±1 everywhere, as for the disjoint ExPolygons of a Section. Returns (r0, c0, coverage).
    """
    found = coverage_runs(u0, v0, u1, v1, rows, cols, samples)
    if found is None:
        return None
    r0, c0, shape, starts, values = found
    cover = np.abs(_expand(starts, values, shape))  # mirrored rings wind the other way
    np.minimum(cover, 1.0, out=cover)
    return r0, c0, cover


def coverage_runs(u0, v0, u1, v1, rows: int, cols: int, samples: int):
    """``coverage_block`` as runs: (r0, c0, (h, w), run starts, signed coverage of each run).

    The running sum along a row changes only at the pixels that received a crossing's
    share, so it is computed on those (sorted by position, summed in float32 in the same
    order as a dense row-by-row ``cumsum`` would add them, so the values are identical)
    and holds from one of them to the next; each row's first pixel starts a run at 0.
    Block pixel (r, c) lies at flat position ``r * w + c``; w includes one spare column.
    """
    i, x, d = crossings(u0, v0, u1, v1, rows * samples)
    if not len(i):
        return None
    i //= samples
    x = np.clip(x, 0.0, cols)
    m = np.minimum(np.floor(x), cols - 1).astype(np.int64)
    frac = (x - m).astype(np.float32)
    w = d.astype(np.float32) / np.float32(samples)
    r0, c0 = int(i.min()), int(m.min())
    h, width = int(i.max()) + 1 - r0, int(m.max()) + 2 - c0
    at = (i - r0) * width + (m - c0)
    # the shares in the order a dense accumulator would receive them: all 1 - frac, then frac
    pos, inverse = np.unique(np.concatenate([at, at + 1]), return_inverse=True)
    acc = np.zeros(len(pos), np.float32)
    np.add.at(acc, inverse, np.concatenate([w * (1.0 - frac), w * frac]))
    row = pos // width
    first = np.searchsorted(row, row, "left")  # index of the row's first entry
    k = np.arange(len(pos)) - first
    grid = np.zeros((h, int(k.max()) + 1), np.float32)
    grid[row, k] = acc
    np.cumsum(grid, axis=1, out=grid)  # each row's running sum, in float32, left to right
    starts, values = pos, grid[row, k]
    row_start = np.arange(h) * width  # every row begins at 0 before its first share
    where = np.searchsorted(starts, row_start, "left")
    starts = np.insert(starts, where, row_start)
    values = np.insert(values, where, np.float32(0.0))
    return r0, c0, (h, width), starts, values


def _expand(starts: np.ndarray, values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Runs (sorted starts, the first at 0) as the (h, w - 1) block, without the spare column."""
    h, w = shape
    flat = np.repeat(values, np.diff(starts, append=h * w))
    return flat.reshape(h, w)[:, :-1]


class Rasterizer:
    """Turns Sections into the (H, W) uint8 images a projector shows, for one Settings.

    Mirroring and rotation are applied to the edge coordinates, not to the image, so the
    scan conversion runs straight in the final frame (no transposed copy of the bitmap).
    """

    def __init__(self, settings: Settings):
        self.width = int(settings.resolution_x)
        self.height = int(settings.resolution_y)
        self.pixel_size = float(settings.pixel_size)
        self.samples = int(settings.antialias)
        self.rotate = int(settings.rotate)
        self.mirror_x = bool(settings.mirror_x)
        self.mirror_y = bool(settings.mirror_y)
        self.gamma = float(settings.gamma)
        self.lut = np.round(255.0 * (np.arange(256) / 255.0) ** self.gamma).astype(np.uint8)
        mask = load_mask(settings.uniformity_mask, self.width, self.height)
        self.mask = None if mask is None else self.orient(mask)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the final image, after rotation."""
        if self.rotate in (90, 270):
            return self.width, self.height
        return self.height, self.width

    def to_pixels(self, edges: np.ndarray):
        """Edges in mm -> (u0, v0, u1, v1) in the final image's pixel units (u across, v down)."""
        scale = 1.0 / self.pixel_size
        w, h = self.width, self.height
        u0, u1 = edges[:, 0] * scale, edges[:, 2] * scale
        v0, v1 = h - edges[:, 1] * scale, h - edges[:, 3] * scale
        if self.mirror_x:
            u0, u1 = w - u0, w - u1
        if self.mirror_y:
            v0, v1 = h - v0, h - v1
        for _ in range(self.rotate // 90):  # np.rot90: new (u, v) = (v, w - u)
            u0, v0, u1, v1 = v0, w - u0, v1, w - u1
            w, h = h, w
        return u0, v0, u1, v1

    def __call__(self, section: Section) -> np.ndarray:
        rows, cols = self.shape
        out = np.zeros((rows, cols), np.uint8)
        e = section_edges(section)
        if not len(e):
            return out
        s = self.samples
        u0, v0, u1, v1 = self.to_pixels(e)
        if s > 1:
            found = coverage_runs(u0, v0 * s, u1, v1 * s, rows, cols, s)
        else:
            found = winding_block(u0, v0, u1, v1, rows, cols)
        if found is None:
            return out
        if s > 1:  # grey levels per run, then expanded: the same per-pixel arithmetic
            r0, c0, shape, starts, values = found
            cover = np.minimum(np.abs(values), np.float32(1.0))
            grey = (cover * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
            if self.gamma != 1.0:
                grey = np.take(self.lut, grey)
            block = _expand(starts, grey, shape)
        else:
            r0, c0, block = found
            block = block.view(np.uint8) * np.uint8(255)
        h, w = block.shape
        if self.mask is not None:
            m = self.mask[r0 : r0 + h, c0 : c0 + w]
            block = ((block.astype(np.uint16) * m + 127) // 255).astype(np.uint8)
        out[r0 : r0 + h, c0 : c0 + w] = block
        return out

    def orient(self, image: np.ndarray) -> np.ndarray:
        return orient(image, self.rotate, self.mirror_x, self.mirror_y)


def orient(image: np.ndarray, rotate: int, mirror_x: bool, mirror_y: bool) -> np.ndarray:
    """Flip left-right (mirror_x), top-bottom (mirror_y), then rotate counter-clockwise."""
    if mirror_x:
        image = image[:, ::-1]
    if mirror_y:
        image = image[::-1]
    if rotate:
        image = np.rot90(image, rotate // 90)
    return np.ascontiguousarray(image)


def load_mask(path: str, width: int, height: int) -> np.ndarray | None:
    """The uniformity mask as an (height, width) uint8 array, or None when ``path`` is empty."""
    if not path:
        return None
    from PIL import Image

    try:
        with Image.open(path) as img:
            mask = np.asarray(img.convert("L"))
    except OSError as exc:
        raise SettingsError(
            f"setting 'uniformity_mask': cannot read {path!r} as an image ({exc})"
        ) from None
    if mask.shape != (height, width):
        raise SettingsError(
            f"setting 'uniformity_mask': {path!r} is {mask.shape[1]}×{mask.shape[0]} px, "
            f"expected resolution_x × resolution_y = {width}×{height}"
        )
    return mask


def rasterize(section: Section, settings: Settings) -> np.ndarray:
    """One Section as the final projector image (see Rasterizer for repeated use)."""
    return Rasterizer(settings)(section)
