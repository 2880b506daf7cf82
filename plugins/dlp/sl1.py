"""Layer images into zip archives: a plain PNG stack (``pngzip``) and a Prusa SL1 job (``sl1``).

An SL1 archive (as PrusaSlicer writes it) holds ``config.ini`` (what the printer reads:
exposure, layer height, counts, material, time), ``prusaslicer.ini`` (the printer, print
and material settings; here the display geometry) and one 8-bit greyscale PNG per layer
named ``jobDir`` + five-digit index + ``.png``. PNGs are encoded on the layer pipeline's
threads (``lipro_dlp.pipeline``: zlib releases the GIL); the archive is written in layer order.
"""

from __future__ import annotations

import contextlib
import functools
import re
import struct
import time
import zipfile
import zlib
from pathlib import Path
from typing import BinaryIO, ClassVar

import numpy as np
from lipro_dlp.pipeline import ImageSink, lit_span
from lipro_dlp.raster import orient
from lipro_dlp.settings import pixel_pitch

from lipro_core.plugin import LayerPlan, LiproError

#: zlib level for layer PNGs: 1 is several times faster than 6 and only a little larger.
PNG_LEVEL = 1


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: np.ndarray, rows: slice | None = None) -> bytes:
    """An (H, W) uint8 image as an 8-bit greyscale PNG (filter type 0 on every row).

    Written with zlib directly: about twice as fast as Pillow's adaptive filtering for
    these mostly-black layers, and zlib releases the GIL, so encoder threads overlap.
    Deflating zeros is most of the work (~5 ms for an empty 2560×1440 layer), so only
    the rows between the first and last lit one (``rows``: ``lit_span(image)``, found if
    not given) are compressed; the black rows above and below are spliced in as cached
    pieces of compressed zeros (``_zeros``).
    """
    h, w = image.shape
    rows = lit_span(image) if rows is None else rows
    r0, r1 = rows.start, rows.stop
    lines = np.zeros((r1 - r0, w + 1), np.uint8)  # each scanline starts with its filter byte
    lines[:, 1:] = image[r0:r1]
    body = lines.data
    before, after = r0 * (w + 1), (h - r1) * (w + 1)
    z = zlib.compressobj(PNG_LEVEL, zlib.DEFLATED, -15)
    deflated = _zeros(before) + z.compress(body) + z.flush(zlib.Z_SYNC_FLUSH) + _zeros(after)
    check = _adler_zeros(zlib.adler32(body, _adler_zeros(1, before)), after)
    data = b"\x78\x01" + deflated + _FINAL_BLOCK + struct.pack(">I", check)
    header = struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", data)
        + _chunk(b"IEND", b"")
    )


#: An empty last deflate block (BFINAL = 1, fixed Huffman codes, end-of-block).
_FINAL_BLOCK = zlib.compressobj(PNG_LEVEL, zlib.DEFLATED, -15).flush(zlib.Z_FINISH)


def _zeros(n: int) -> bytes:
    """Raw deflate blocks for n zero bytes, ending byte-aligned and not final.

    Each piece comes from a fresh compressor ended by a sync flush, so it refers to no
    earlier data and pieces can be concatenated; n is split into powers of two.
    """
    return b"".join(_zero_piece(k) for k in range(n.bit_length()) if n >> k & 1)


@functools.lru_cache(maxsize=64)
def _zero_piece(k: int) -> bytes:
    z = zlib.compressobj(PNG_LEVEL, zlib.DEFLATED, -15)
    return z.compress(bytes(1 << k)) + z.flush(zlib.Z_SYNC_FLUSH)


def _adler_zeros(value: int, n: int) -> int:
    """Adler-32 ``value`` continued over n zero bytes (s1 stays, s2 grows by n·s1)."""
    s1, s2 = value & 0xFFFF, value >> 16
    return ((s2 + n * s1) % 65521) << 16 | s1


def job_name(target: str) -> str:
    """The archive's stem with anything but letters, digits, '-', '_' and '.' made '_'."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", Path(target).stem) or "job"


class Spool:
    """A file for ``zipfile`` to write and seek in memory; ``drain`` appends what it holds to
    the file on disk.

    ``ZipFile`` makes about six system calls per member (seeks, tell, the header written
    twice, the data); each lets go of the GIL, and on a busy interpreter getting it back can
    take a switch interval (5 ms), so the thread writing the archive falls behind the planner.
    Here those are memory copies, and the disk sees one write per ``LIMIT`` bytes. ``zipfile``
    only seeks back into the member it is writing, so draining between members is safe; the
    archive's bytes are those a real file gets.
    """

    #: bytes held before ``drain`` writes them out
    LIMIT = 1 << 20

    def __init__(self, file: BinaryIO):
        self.file = file
        self.base = 0  # offset of buf[0] in the file
        self.buf = bytearray()
        self.pos = 0

    def write(self, data: bytes) -> int:
        at = self.pos - self.base
        n = len(data)
        self.buf[at : at + n] = data
        self.pos += n
        return n

    def tell(self) -> int:
        return self.pos

    def seek(self, offset: int, whence: int = 0) -> int:
        if whence != 0 or not self.base <= offset <= self.base + len(self.buf):
            raise OSError(f"cannot seek to {offset} (whence {whence}) in the spooled archive")
        self.pos = offset
        return offset

    def flush(self) -> None:
        """Nothing: ``drain`` writes (``zipfile`` calls this once, on closing)."""

    def drain(self, limit: int = 0) -> None:
        """Write the held bytes to the file once there are more than ``limit``."""
        if len(self.buf) > limit:
            self.file.write(self.buf)
            self.base += len(self.buf)
            self.pos = self.base
            self.buf.clear()


class PngZipSink(ImageSink):
    """A zip of layer PNGs named job00000.png, job00001.png, ... in layer order."""

    name: ClassVar[str] = "pngzip"
    description: ClassVar[str] = "zip of 8-bit greyscale PNG layer images"
    suffixes: ClassVar[tuple[str, ...]] = (".zip",)

    def begin(self) -> None:
        self.job = job_name(self.target)
        try:
            self.file = open(self.target, "wb")  # noqa: SIM115 - closed by finish/discard
        except OSError as exc:
            raise LiproError(f"cannot write {self.target!r}: {exc.strerror or exc}") from None
        self.spool = Spool(self.file)
        self.zip = zipfile.ZipFile(self.spool, "w", zipfile.ZIP_STORED)

    def layer_name(self, k: int) -> str:
        """The archive member of layer k (0-based)."""
        return f"{self.job}{k:05d}.png"

    def encode(self, image: np.ndarray, layer: LayerPlan, rows: slice) -> bytes:
        return encode_png(image, rows)

    def store(self, k: int, data: bytes) -> None:
        self.zip.writestr(self.layer_name(k), data)
        self.spool.drain(Spool.LIMIT)

    def extra_files(self) -> dict[str, str]:
        """Text files added after the layers (the SL1 sink's ini files)."""
        return {}

    def finish(self) -> None:
        for name, text in self.extra_files().items():
            self.zip.writestr(name, text, compress_type=zipfile.ZIP_DEFLATED)
        self.zip.close()
        self.spool.drain()
        self.file.close()

    def discard(self) -> None:
        file = getattr(self, "file", None)
        if file is not None:
            with contextlib.suppress(ValueError):  # a member half written: nothing to end
                self.zip.close()
            file.close()
            Path(self.target).unlink(missing_ok=True)


def prusa_display(rotate: int, mirror_x: bool, mirror_y: bool) -> tuple[str, bool, bool]:
    """PrusaSlicer's (display_orientation, display_mirror_x, display_mirror_y) for our image trafo.

    PrusaSlicer maps the top view to the PNG as: landscape, the view (y up) mirrored in x if
    display_mirror_x and in y if display_mirror_y; portrait, x and y swapped (model x
    along the rows, y along the columns) with mirror_x and mirror_y inverted. The combination
    that equals ours is found by applying both to a small asymmetric array.
    """
    probe = np.arange(6).reshape(2, 3)
    ours = orient(probe, rotate, mirror_x, mirror_y)
    for orientation in ("landscape", "portrait"):
        for mx in (False, True):
            for my in (False, True):
                if np.array_equal(_prusa_image(probe, orientation, mx, my), ours):
                    return orientation, mx, my
    raise AssertionError("every rotate/mirror combination has a PrusaSlicer equivalent")


def _prusa_image(view: np.ndarray, orientation: str, mx: bool, my: bool) -> np.ndarray:
    if orientation == "portrait":
        image = view[::-1].T
        mx, my = not mx, not my
    else:
        image = view
    if mx:
        image = image[:, ::-1]
    if my:
        image = image[::-1]
    return image


def _num(value: float) -> str:
    return f"{value:.6g}"


class Sl1Sink(PngZipSink):
    """A Prusa SL1 print job (.sl1): config.ini, prusaslicer.ini and the layer PNGs."""

    name: ClassVar[str] = "sl1"
    description: ClassVar[str] = "Prusa SL1 archive (config.ini, prusaslicer.ini, layer PNGs)"
    suffixes: ClassVar[tuple[str, ...]] = (".sl1",)

    def config_ini(self) -> dict[str, str]:
        s = self.settings
        return {
            "action": "print",
            "expTime": _num(s.exposure_time),
            "expTimeFirst": _num(s.bottom_exposure_time),
            "expUserProfile": "0",
            "fileCreationTimestamp": time.strftime("%Y-%m-%d at %H:%M:%S UTC", time.gmtime()),
            "hollow": "0",
            "jobDir": self.job,
            "layerHeight": _num(s.layer_height),
            "materialName": s.material_name,
            "numFade": str(s.fade_layers),
            "numFast": str(self.count - self.slow),
            "numSlow": str(self.slow),
            "printProfile": s.print_profile,
            "printTime": f"{self.print_time:.1f}",
            "printerModel": s.printer_model,
            "printerProfile": s.printer_profile,
            "printerVariant": s.printer_variant,
            "prusaSlicerVersion": "LIPRO",
            "usedMaterial": f"{self.material / 1000.0:.6f}",
        }

    def prusaslicer_ini(self) -> dict[str, str]:
        s = self.settings
        orientation, mx, my = prusa_display(s.image_rotate, s.mirror_x, s.mirror_y)
        p, py = pixel_pitch(s)
        return {
            "area_fill": _num(s.area_fill),
            "display_height": _num(s.resolution_y * py),
            "display_mirror_x": str(int(mx)),
            "display_mirror_y": str(int(my)),
            "display_orientation": orientation,
            "display_pixels_x": str(s.resolution_x),
            "display_pixels_y": str(s.resolution_y),
            "display_width": _num(s.resolution_x * p),
            "exposure_time": _num(s.exposure_time),
            "faded_layers": str(s.fade_layers),
            "gamma_correction": _num(s.gamma),
            "initial_exposure_time": _num(s.bottom_exposure_time),
            "initial_layer_height": _num(s.first_layer_height),
            "layer_height": _num(s.layer_height),
            "max_print_height": _num(s.max_height),
            "printer_model": s.printer_model,
            "printer_settings_id": s.printer_profile,
            "printer_technology": "SLA",
            "printer_variant": s.printer_variant,
            "sla_material_settings_id": s.material_name,
            "sla_print_settings_id": s.print_profile,
        }

    def extra_files(self) -> dict[str, str]:
        def ini(values: dict[str, str]) -> str:
            return "".join(f"{k} = {v}\n" for k, v in values.items())

        return {
            "config.ini": ini(self.config_ini()),
            "prusaslicer.ini": ini(self.prusaslicer_ini()),
        }
