"""Section -> projector bitmap: the core's pixel-centre scan conversion (``lipro_core.raster``)
in the projector's frame, with mirrors, rotation, gamma and the uniformity mask.

Pixel/mm convention (docs/dlp.md, docs/img/dlp-pixels.png), for the landscape image of
``resolution_y`` rows (H) by ``resolution_x`` columns (W), before ``mirror_*``/``image_rotate``:
pixel (i, j) — row i from the top, column j from the left — has its centre at

    x = (j + 0.5) * pixel_size,   y = (H - i - 0.5) * pixel_size_y

(``pixel_size_y`` is ``pixel_size`` unless the display's pixels are not square)

so the image is the top view of the build plate with y up. A pixel is lit when its centre
lies inside the section; a centre exactly on an edge is lit on left/top edges and dark on
right/bottom ones (of the final image), so two abutting parts never share or miss a pixel.
"""

from __future__ import annotations

import numpy as np
from lipro_dlp.settings import pixel_pitch

from lipro_core.errors import SettingsError
from lipro_core.raster import coverage_runs, expand, run_total, section_edges, winding_block
from lipro_core.section import Section
from lipro_core.settings import Settings


class Rasterizer:
    """Turns Sections into the (H, W) uint8 images a projector shows, for one Settings.

    Mirroring and rotation are applied to the edge coordinates, not to the image, so the
    scan conversion runs straight in the final frame (no transposed copy of the bitmap).
    """

    def __init__(self, settings: Settings):
        self.width = int(settings.resolution_x)
        self.height = int(settings.resolution_y)
        self.pixel_size, self.pixel_height = pixel_pitch(settings)
        self.samples = int(settings.antialias)
        self.rotate = int(settings.image_rotate)
        self.mirror_x = bool(settings.mirror_x)
        self.mirror_y = bool(settings.mirror_y)
        self.gamma = float(settings.gamma)
        self.lut = np.round(255.0 * (np.arange(256) / 255.0) ** self.gamma).astype(np.uint8)
        mask = load_mask(settings.uniformity_mask, self.width, self.height)
        self.mask = None if mask is None else self.orient(mask)

    @property
    def pixel_area(self) -> float:
        """mm² of build plate under one pixel."""
        return self.pixel_size * self.pixel_height

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the final image, after rotation."""
        if self.rotate in (90, 270):
            return self.width, self.height
        return self.height, self.width

    def to_pixels(self, edges: np.ndarray):
        """Edges in mm -> (u0, v0, u1, v1) in the final image's pixel units (u across, v down)."""
        sx, sy = 1.0 / self.pixel_size, 1.0 / self.pixel_height
        w, h = self.width, self.height
        u0, u1 = edges[:, 0] * sx, edges[:, 2] * sx
        v0, v1 = h - edges[:, 1] * sy, h - edges[:, 3] * sy
        if self.mirror_x:
            u0, u1 = w - u0, w - u1
        if self.mirror_y:
            v0, v1 = h - v0, h - v1
        for _ in range(self.rotate // 90):  # np.rot90: new (u, v) = (v, w - u)
            u0, v0, u1, v1 = v0, w - u0, v1, w - u1
            w, h = h, w
        return u0, v0, u1, v1

    def __call__(self, section: Section) -> np.ndarray:
        return self.render(section)[0]

    def render(self, section: Section) -> tuple[np.ndarray, float]:
        """The image and its lit pixels (grey ones counted by their share of 255)."""
        return self.place(*self.block(section))

    def block(self, section: Section) -> tuple[int, int, np.ndarray, float]:
        """``(r0, c0, block, lit)``: the image's part-covering block, whose top-left pixel is
        (r0, c0) (outside it the image is dark), and the lit pixels (``render``'s).

        The lit count is summed over the block only, not the whole display (at 12K, a sum
        over every pixel costs more than the scan conversion); the block is what a worker
        process sends back for a layer instead of the whole image.
        """
        empty = np.zeros((0, 0), np.uint8)
        e = section_edges(section)
        if not len(e):
            return 0, 0, empty, 0.0
        rows, cols = self.shape
        s = self.samples
        u0, v0, u1, v1 = self.to_pixels(e)
        if s > 1:
            found = coverage_runs(u0, v0 * s, u1, v1 * s, rows, cols, s)
        else:
            found = winding_block(u0, v0, u1, v1, rows, cols)
        if found is None:
            return 0, 0, empty, 0.0
        if s > 1:  # grey levels per run, then expanded: the same per-pixel arithmetic
            r0, c0, shape, starts, values = found
            cover = np.minimum(np.abs(values), np.float32(1.0))
            grey = (cover * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
            if self.gamma != 1.0:
                grey = np.take(self.lut, grey)
            block = expand(starts, grey, shape)
            if self.mask is None:  # the block's sum from its runs, not its pixels
                return r0, c0, block, np.float64(run_total(starts, grey, shape)) / 255.0
        else:
            r0, c0, block = found
            block = block.view(np.uint8) * np.uint8(255)
        h, w = block.shape
        if self.mask is not None:
            m = self.mask[r0 : r0 + h, c0 : c0 + w]
            block = ((block.astype(np.uint16) * m + 127) // 255).astype(np.uint8)
        return r0, c0, block, self.lit(block)

    def place(self, r0: int, c0: int, block: np.ndarray, lit: float) -> tuple[np.ndarray, float]:
        """``block``'s (image, lit): the whole image, dark outside the block."""
        out = np.zeros(self.shape, np.uint8)
        h, w = block.shape
        out[r0 : r0 + h, c0 : c0 + w] = block
        return out, lit

    def lit(self, image: np.ndarray) -> float:
        """Lit pixels of an image or block: grey ones counted by their share of 255."""
        return float(np.count_nonzero(image)) if self.samples == 1 else image.sum() / 255.0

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
