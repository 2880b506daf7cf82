"""Elegoo ``.goo`` (format V3.0): what Elegoo's Mars 5 and Saturn 4 printers print from USB.

Written from Elegoo's published description ("Goo Format Spec", github.com/elegooofficial/GOO);
every number is big-endian. The file is

    header (195 477 bytes: names, previews, machine and exposure settings, totals)
    one record per layer: its definition (z, exposure, motions, PWM), 0x0D0A, the size of
        the image data, the image data (0x55, run-length encoded pixels, checksum), 0x0D0A
    the ending string 00 00 00 07 00 00 00 'D' 'L' 'P' 00

The image is the layer's pixels row after row, as runs (``encode_runs``): all-black,
all-white and grey runs with a 4-, 12-, 20- or 28-bit length, and short runs whose value
differs from the previous run's by at most 15. The checksum is the complement of the byte
sum of the runs (not counting the 0x55), as Elegoo's printers and UVtools check it.

The sink streams: the header goes first with the totals still zero, each layer is encoded
on the pipeline's threads and appended in order, and the header is written again at the end
with the layer count, print time, volume and the previews.
"""

from __future__ import annotations

import os
import struct
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
from lipro_dlp.pipeline import ImageSink, lit_span
from lipro_dlp.settings import pixel_pitch

from lipro_core import __version__
from lipro_core.plugin import LayerPlan, LiproError

VERSION = b"V3.0"
MAGIC = bytes([0x07, 0x00, 0x00, 0x00, 0x44, 0x4C, 0x50, 0x00])
DELIMITER = b"\r\n"
ENDING = bytes([0x00, 0x00, 0x00]) + MAGIC
LAYER_MAGIC = 0x55
#: (width, height) of the small and big previews, RGB565.
PREVIEWS = ((116, 116), (290, 290))
#: Longest run one chunk holds (28-bit length).
MAX_RUN = (1 << 28) - 1
#: g/cm³ used for the header's resin weight (typical standard resins are 1.05-1.2).
RESIN_DENSITY = 1.1

#: Elegoo printers that read .goo, by the name written in the file: (columns, rows) of their
#: LCD. The profiles elegoo-*.toml cite Elegoo's specification pages.
PRINTERS = {
    "Mars 5 Ultra": (8520, 4320),
    "Saturn 4 Ultra": (11520, 5120),
}

# Header fields after the previews, in file order (struct codes, big-endian).
_HEAD = ">4s8s32s24s24s32s32s32sHHH"
_TAIL = ">IHH??ffff f?f ffffff fI ffffffff ffffffff HH?Ifff8sI?H".replace(" ", "")
HEADER_SIZE = (
    struct.calcsize(_HEAD)
    + sum(2 * w * h + len(DELIMITER) for w, h in PREVIEWS)
    + struct.calcsize(_TAIL)
)
# A layer's definition: pause flag, pause z, z, exposure, off time, before-lift, after-lift
# and after-retract waits, lift, second lift, retract and second retract (distance, speed),
# light PWM.
_LAYER = ">Hffff fff ffffffff H".replace(" ", "")


def image_runs(image: np.ndarray, rows: slice | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The (values, lengths) of the maximal runs of equal pixels, rows read one after another.

    Only the rows between the first and the last lit one (``rows``: ``lit_span(image)``,
    found if not given) are compared; the black above and below joins the first and last run.
    """
    h, w = image.shape
    n = h * w
    rows = lit_span(image) if rows is None else rows
    if rows.start == rows.stop:
        return np.zeros(1, np.uint8), np.array([n], np.int64)
    a, b = rows.start * w, rows.stop * w
    seg = image.reshape(-1)[a:b]
    starts = np.concatenate(([0], changes(seg)))
    values = seg[starts]
    lengths = np.diff(np.append(starts, b - a)).astype(np.int64)
    if a:  # rows above are black, and so is the segment's first pixel of a lit row
        if values[0] == 0:
            lengths[0] += a
        else:
            values, lengths = np.append(np.uint8(0), values), np.append(np.int64(a), lengths)
    if b < n:
        if values[-1] == 0:
            lengths[-1] += n - b
        else:
            values, lengths = np.append(values, np.uint8(0)), np.append(lengths, np.int64(n - b))
    return values, lengths


def changes(seg: np.ndarray) -> np.ndarray:
    """The indices i ≥ 1 where ``seg[i] != seg[i - 1]``, in order.

    Compares eight pixels at a time (each 8-byte word against the word one byte further on),
    then looks pixel by pixel only inside the few words where something changes.
    """
    n = len(seg)
    if n % 8 or n < 16:
        return np.flatnonzero(seg[1:] != seg[:-1]) + 1
    m = n // 8
    end = 8 * (m - 1)
    words = seg.view(np.uint64)
    ahead = seg[1 : end + 1].view(np.uint64)
    j = np.flatnonzero(words[:-1] != ahead)
    i = (j[:, None] * 8 + np.arange(8)).ravel()
    i = i[seg[i] != seg[i + 1]]
    tail = end + np.flatnonzero(seg[end:-1] != seg[end + 1 :])
    return np.concatenate((i, tail)) + 1


def encode_runs(values: np.ndarray, lengths: np.ndarray) -> bytes:
    """Runs as a .goo image: 0x55, the chunks, the checksum (vectorised, no per-run Python).

    Runs longer than ``MAX_RUN`` are split. A grey run up to 255 long whose value is within
    15 of the previous run's becomes a one- or two-byte difference chunk.
    """
    values = np.asarray(values, np.uint8)
    lengths = np.asarray(lengths, np.int64)
    if len(lengths) and lengths.max() > MAX_RUN:
        values, lengths = _split(values, lengths)
    v = values.astype(np.int64)
    prev = np.concatenate(([-1000], v[:-1]))  # no difference chunk for the first run
    delta = v - prev
    grey = (v > 0) & (v < 255)
    diff = grey & (np.abs(delta) <= 15) & (lengths <= 255)
    kind = np.where(v == 0, 0, np.where(v == 255, 3, 1))
    size_code = np.searchsorted(np.array([16, 1 << 12, 1 << 20]), lengths, side="right")
    size = np.where(diff, 1 + (lengths > 1), 1 + (kind == 1) + size_code)
    at = np.concatenate(([0], np.cumsum(size)[:-1])) + 1  # 0x55 comes first
    out = np.zeros(int(size.sum()) + 2, np.uint8)
    out[0] = LAYER_MAGIC

    d, r = diff, ~diff
    out[at[d]] = 0x80 | ((delta[d] < 0) << 5) | ((lengths[d] > 1) << 4) | np.abs(delta[d])
    two = d & (lengths > 1)
    out[at[two] + 1] = lengths[two]

    out[at[r]] = (kind[r] << 6) | (size_code[r] << 4) | (lengths[r] & 0xF)
    g = r & (kind == 1)
    out[at[g] + 1] = v[g]
    first = at + 1 + (kind == 1)  # where the length's high bytes start
    for nbytes in (1, 2, 3):
        m = r & (size_code == nbytes)
        for i in range(nbytes):
            shift = 4 + 8 * (nbytes - 1 - i)
            out[first[m] + i] = (lengths[m] >> shift) & 0xFF
    out[-1] = ~np.uint8(out[1:-1].sum(dtype=np.uint64) & 0xFF)
    return out.tobytes()


def _split(values: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pieces = (lengths - 1) // MAX_RUN + 1
    out_values = np.repeat(values, pieces)
    out_lengths = np.full(int(pieces.sum()), MAX_RUN, np.int64)
    last = np.cumsum(pieces) - 1
    out_lengths[last] = lengths - (pieces - 1) * MAX_RUN
    return out_values, out_lengths


def encode_image(image: np.ndarray, rows: slice | None = None) -> bytes:
    """An (H, W) uint8 layer image as .goo image data (``rows`` as for ``image_runs``)."""
    return encode_runs(*image_runs(image, rows))


def rgb565(rgb: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 picture as big-endian RGB565 words."""
    c = rgb.astype(np.uint16)
    word = (c[..., 0] >> 3) << 11 | (c[..., 1] >> 2) << 5 | (c[..., 2] >> 3)
    return word.astype(">u2").tobytes()


def previews(model) -> list[bytes]:
    """The small and big previews: a shaded view of the part, RGB565 (black without a model)."""
    if model is None or not model.meshes:
        return [bytes(2 * w * h) for w, h in PREVIEWS]
    from lipro_core.geometry.render import shaded

    big = shaded(model.meshes, max(PREVIEWS), background=(0, 0, 0)).convert("RGB")
    return [rgb565(np.asarray(big.resize(size))) for size in PREVIEWS]


def _motion(s) -> tuple[float, float, float, float]:
    """(lift and retract distance mm, lift speed mm/min, retract speed mm/min, settle s)."""
    mm_min = 60.0
    speeds = mm_min * float(s.lift_speed), mm_min * float(s.retract_speed)
    return float(s.lift_distance), *speeds, float(s.settle_time)


def _name(text: str, size: int) -> bytes:
    return text.encode("utf-8")[: size - 1].ljust(size, b"\0")


class GooSink(ImageSink):
    """An Elegoo .goo file, streamed layer by layer."""

    name: ClassVar[str] = "goo"
    description: ClassVar[str] = "Elegoo .goo V3.0 (header, RGB565 previews, RLE layers)"
    suffixes: ClassVar[tuple[str, ...]] = (".goo",)

    def begin(self) -> None:
        s = self.settings
        printer = str(s.printer_model)
        known = PRINTERS.get(printer)
        have = (int(s.resolution_x), int(s.resolution_y))
        if known is not None and have != known:
            raise LiproError(
                f"-o {self.target}: resolution_x × resolution_y is {have[0]}×{have[1]} px but "
                f"the file names printer_model {printer!r}, whose LCD is {known[0]}×{known[1]}; "
                f"use its profile or set printer_model to the printer that will print it"
            )
        self.path = Path(self.target)
        self.partial = self.path.with_name(self.path.name + ".part")
        try:
            self.file = open(self.partial, "wb")  # noqa: SIM115 - closed in finish/discard
        except OSError as exc:
            raise LiproError(f"cannot write {self.target!r}: {exc.strerror or exc}") from None
        self.file.write(bytes(HEADER_SIZE))
        self.volume = 0.0

    def encode(self, image: np.ndarray, layer: LayerPlan, rows: slice) -> bytes:
        s = self.settings
        lift, up, down, settle = _motion(s)
        definition = struct.pack(
            _LAYER,
            0,  # no pause
            float(s.max_height),
            layer.z,
            layer.exposure,
            settle,  # off time (used in light-off delay mode)
            0.0,  # wait before lift
            0.0,  # wait after lift
            settle,  # wait after retract, before the exposure
            lift,
            up,
            0.0,
            0.0,
            lift,
            down,
            0.0,
            0.0,
            255,
        )
        data = encode_image(image, rows)
        return definition + DELIMITER + struct.pack(">I", len(data)) + data + DELIMITER

    def store(self, k: int, data: bytes) -> None:
        self.file.write(data)

    def finish(self) -> None:
        self.file.write(ENDING)
        self.file.seek(0)
        self.file.write(self.header())
        self.file.close()
        os.replace(self.partial, self.path)

    def discard(self) -> None:
        f = getattr(self, "file", None)
        if f is not None:
            f.close()
            Path(self.partial).unlink(missing_ok=True)

    def header(self) -> bytes:
        """The header with this job's settings and totals."""
        s = self.settings
        rows, cols = self.shape or (int(s.resolution_y), int(s.resolution_x))
        px, py = pixel_pitch(s)
        width, depth = int(s.resolution_x) * px, int(s.resolution_y) * py
        if int(s.image_rotate) in (90, 270):
            width, depth = depth, width
        aa = int(s.antialias)
        head = struct.pack(
            _HEAD,
            VERSION,
            MAGIC,
            _name("LIPRO", 32),
            _name(__version__, 24),
            _name(time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()), 24),
            _name(str(s.printer_model), 32),
            _name("MSLA", 32),
            _name(str(s.material_name), 32),
            aa,
            1 if aa > 1 else 0,  # grey level
            0,  # blur level
        )
        small, big = previews(self.model)
        lift, up, down, settle = _motion(s)
        volume = self.material  # mm³
        tail = struct.pack(
            _TAIL,
            self.count,
            cols,
            rows,
            bool(s.mirror_x),
            bool(s.mirror_y),
            width,
            depth,
            float(s.max_height),
            float(s.layer_height),
            float(s.exposure_time),
            True,  # delay mode: the static waits below
            settle,  # turn-off time
            0.0,  # bottom: wait before lift
            0.0,  # bottom: wait after lift
            settle,  # bottom: wait after retract
            0.0,
            0.0,
            settle,
            float(s.bottom_exposure_time),
            int(s.bottom_layers),
            lift,  # bottom lift distance and speed
            up,
            lift,  # lift distance and speed
            up,
            lift,  # bottom retract distance and speed
            down,
            lift,  # retract distance and speed
            down,
            0.0,  # second-stage lift and retract: not used
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            255,  # bottom light PWM
            255,  # light PWM
            False,  # normal mode: the header's settings
            round(self.print_time),
            volume,
            volume / 1000.0 * RESIN_DENSITY,
            0.0,  # price
            _name("$", 8),
            HEADER_SIZE,  # the layers start right after the header
            True,  # grey values 0x00-0xff
            int(s.fade_layers),
        )
        return head + small + DELIMITER + big + DELIMITER + tail
