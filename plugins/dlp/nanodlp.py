"""NanoDLP plates (``.nanodlp``): the layer PNGs and the JSON files NanoDLP's import reads.

From NanoDLP's description of its format (docs.nanodlp.com, "NanoDLP / ZIP File Format"): a
zip holding ``1.png`` … ``N.png`` (one 8-bit greyscale image per layer, 1-based, no leading
zeros) and ``meta.json`` (the program that made it), ``plate.json`` (the plate: layer count,
thickness, pixel size, area, bounding box), ``info.json`` (per layer: lit area and its
bounding box in pixels), ``profile.json`` (the exposure and lift settings the plate was
sliced for) and ``options.json`` (the slicer settings: resolution, pixel size, thickness;
also written as ``slicer.json``, the name UVtools reads). NanoDLP takes thicknesses and
resolutions in micrometres. The PNGs are the SL1 sink's (``encode_png``).
"""

from __future__ import annotations

import json
import time
from typing import ClassVar

import numpy as np
from lipro_dlp.pipeline import lit_rows
from lipro_dlp.settings import pixel_pitch
from lipro_dlp.sl1 import PngZipSink

from lipro_core import __version__
from lipro_core.plugin import LayerPlan


def _um(mm: float) -> float:
    return round(mm * 1000.0, 3)


class NanoDlpSink(PngZipSink):
    """A NanoDLP plate: 1.png … N.png, meta.json, plate.json, info.json, profile.json."""

    name: ClassVar[str] = "nanodlp"
    description: ClassVar[str] = "NanoDLP plate (1.png … N.png, meta/plate/info/profile JSON)"
    suffixes: ClassVar[tuple[str, ...]] = (".nanodlp",)

    def begin(self) -> None:
        super().begin()
        self.info: list[dict] = []
        self.top = 0.0
        self.box = [np.inf, np.inf, -np.inf, -np.inf]  # x0, y0, x1, y1 in pixels

    def layer_name(self, k: int) -> str:
        return f"{k + 1}.png"

    def write(self, layer: LayerPlan) -> None:
        super().write(layer)
        self.top = layer.z
        image = layer.image
        rows = lit_rows(image)
        entry = {"TotalSolidArea": round(float(layer.info.get("lit_area", 0.0)), 5)}
        if len(rows):
            cols = np.flatnonzero(image[rows[0] : rows[-1] + 1].any(axis=0))
            x0, y0, x1, y1 = int(cols[0]), int(rows[0]), int(cols[-1]), int(rows[-1])
            entry.update(MinX=x0, MinY=y0, MaxX=x1, MaxY=y1)
            b = self.box
            self.box = [min(b[0], x0), min(b[1], y0), max(b[2], x1), max(b[3], y1)]
        self.info.append(entry)

    def extra_files(self) -> dict[str, str]:
        s = self.settings
        px, py = pixel_pitch(s)
        h, w = self.shape or (int(s.resolution_y), int(s.resolution_x))
        x0, y0, x1, y1 = self.box if np.isfinite(self.box[0]) else (0, 0, -1, -1)
        now = int(time.time())
        meta = {
            "FormatVersion": 1,
            "Distro": "generic",
            "Program": "LIPRO",
            "Version": __version__,
            "OS": "linux",
            "Arch": "",
            "Profile": False,
        }
        plate = {
            "PlateID": 0,
            "Profile": str(s.material_name),
            "CreatedDate": now,
            "Updated": now,
            "LayersCount": self.count,
            "XRes": _um(px),
            "YRes": _um(py),
            "ZRes": _um(float(s.layer_height)),
            "TotalSolidArea": self.info[0]["TotalSolidArea"] if self.info else 0.0,
            "Volume": round(self.material, 3),  # mm³
            "PrintEst": round(self.print_time),
            "XMin": round(x0 * px, 4),
            "XMax": round((x1 + 1) * px, 4),
            "YMin": round(y0 * py, 4),
            "YMax": round((y1 + 1) * py, 4),
            "ZMin": 0.0,
            "ZMax": round(
                float(s.first_layer_height) + (self.count - 1) * float(s.layer_height), 4
            ),
        }
        profile = {
            "Title": str(s.material_name),
            "Depth": _um(float(s.layer_height)),
            "SupportDepth": _um(float(s.first_layer_height)),
            "CureTime": float(s.exposure_time),
            "SupportCureTime": float(s.bottom_exposure_time),
            "SupportLayerNumber": int(s.bottom_layers),
            "TransitionalLayer": int(s.fade_layers),
            "WaitHeight": float(s.lift_distance),
            "WaitAfterPrint": float(s.settle_time),
            "AntiAlias": int(s.antialias),
            "ImageMirror": int(bool(s.mirror_x)),
            "ImageRotate": int(s.image_rotate) // 90,
        }
        options = {
            "Type": "png",
            "PWidth": w,
            "PHeight": h,
            "XPixelSize": px,
            "YPixelSize": py,
            "Thickness": _um(float(s.layer_height)),
            "SupportDepth": _um(float(s.first_layer_height)),
            "SupportLayerNumber": int(s.bottom_layers),
            "LayerCount": self.count,
            "AntiAlias": int(s.antialias),
        }

        def text(value) -> str:
            return json.dumps(value, indent=2) + "\n"

        return {
            "meta.json": text(meta),
            "plate.json": text(plate),
            "info.json": text(self.info),
            "profile.json": text(profile),
            "options.json": text(options),
            "slicer.json": text(options),
        }
