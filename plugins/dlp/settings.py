"""Settings of the dlp technology: projector geometry, image, exposure, Z stage, SL1 metadata."""

from __future__ import annotations

from lipro_core.plugin import Schema, Setting, machine_setting, with_machine_settings

_START = "G21\nG90\nG28 Z\nM400"
_END = "G1 Z{max_height} F{lift_feed}\nM400\nM84"


SCHEMA = with_machine_settings(
    Schema(
        [
            # Layers
            machine_setting(
                "layer_height", 0.05, 0.005, 0.5, "thickness of every layer after the first"
            ),
            machine_setting("first_layer_height", 0.05, 0.005, 0.5, "thickness of the first layer"),
            # Projector geometry
            Setting(
                "resolution_x",
                "int",
                1920,
                "px",
                "projector width in pixels (landscape, before image_rotate)",
                1,
                16384,
            ),
            Setting(
                "resolution_y",
                "int",
                1080,
                "px",
                "projector height in pixels (landscape, before image_rotate)",
                1,
                16384,
            ),
            Setting(
                "pixel_size",
                "float",
                0.05,
                "mm",
                "edge of one square pixel on the build plate",
                0.001,
                1.0,
            ),
            Setting(
                "pixel_size_y",
                "float",
                0.0,
                "mm",
                "height of a pixel on the build plate when pixels are not square (0 = pixel_size)",
                0.0,
                1.0,
            ),
            Setting(
                "image_rotate",
                "int",
                0,
                "deg",
                "turn the image counter-clockwise, after mirroring (rotate turns the part)",
                choices=(0, 90, 180, 270),
            ),
            Setting("mirror_x", "bool", False, "", "flip the image left-right (before rotating)"),
            Setting("mirror_y", "bool", False, "", "flip the image top-bottom (before rotating)"),
            # Image
            Setting(
                "antialias",
                "int",
                1,
                "",
                "samples per pixel edge (1 = binary image)",
                choices=(1, 2, 4, 8),
            ),
            Setting(
                "gamma",
                "float",
                1.0,
                "power",
                "grey = 255 * coverage ** gamma for anti-aliased edges",
                0.1,
                10.0,
            ),
            Setting(
                "uniformity_mask",
                "str",
                "",
                "",
                "greyscale PNG (resolution_x × resolution_y) "
                "multiplied into every image to even out the light; empty = none",
            ),
            # Exposure
            Setting("exposure_time", "float", 8.0, "s", "exposure of a normal layer", 0.01, 600.0),
            Setting(
                "bottom_exposure_time",
                "float",
                35.0,
                "s",
                "exposure of the bottom layers",
                0.01,
                600.0,
            ),
            Setting(
                "bottom_layers", "int", 3, "", "layers exposed for bottom_exposure_time", 0, 10000
            ),
            Setting(
                "fade_layers",
                "int",
                5,
                "",
                "layers after the bottom ones whose exposure fades linearly to exposure_time",
                0,
                10000,
            ),
            # Supports and pad (lipro_dlp.supports)
            Setting(
                "supports",
                "bool",
                False,
                "",
                "straight columns under every island and overhang, from the plate or the part",
            ),
            Setting(
                "support_angle",
                "float",
                45.0,
                "°",
                "overhang threshold from the horizontal (layer_height / tan(angle) beyond the "
                "layer below is supported)",
                1.0,
                89.0,
            ),
            Setting("support_diameter", "float", 1.0, "mm", "column diameter", 0.1, 10.0),
            Setting(
                "support_tip_diameter",
                "float",
                0.4,
                "mm",
                "diameter where a column meets the part",
                0.05,
                5.0,
            ),
            Setting(
                "support_tip_length", "float", 1.0, "mm", "length of the tapered tip", 0.0, 20.0
            ),
            Setting(
                "support_spacing",
                "float",
                2.0,
                "mm",
                "columns on a grid this far apart under an overhang",
                0.2,
                50.0,
            ),
            Setting(
                "pad_layers",
                "int",
                0,
                "",
                "layers of a pad under the part and the columns (0 = none), at the bottom exposure",
                0,
                1000,
            ),
            Setting("pad_margin", "float", 2.0, "mm", "pad beyond the part and columns", 0.0, 50.0),
            # Z stage
            Setting(
                "lift_distance", "float", 5.0, "mm", "peel lift above the layer height", 0.0, 100.0
            ),
            Setting("lift_speed", "float", 1.0, "mm/s", "speed of the peel lift", 0.01, 100.0),
            Setting(
                "retract_speed",
                "float",
                3.0,
                "mm/s",
                "speed back down to the layer height",
                0.01,
                100.0,
            ),
            Setting(
                "settle_time",
                "float",
                1.0,
                "s",
                "wait after the stage stops, before exposing",
                0.0,
                600.0,
            ),
            machine_setting("max_height", 150.0, 1.0, 2000.0, "highest build-plate position"),
            machine_setting(
                "max_speed", 20.0, 0.01, 200.0, "fastest Z move the guard lets through"
            ),
            machine_setting("baudrate", 115200, 300, 4000000, "serial speed of the Z-stage board"),
            machine_setting(
                "start_gcode",
                _START,
                None,
                None,
                "sent once before the first layer ({setting} "
                "placeholders, plus {lift_feed} and {retract_feed} in mm/min)",
            ),
            machine_setting(
                "end_gcode", _END, None, None, "sent once after the last layer (same placeholders)"
            ),
            # Display
            Setting(
                "display", "int", 0, "", "index of the display (monitor) the projector is on", 0, 16
            ),
            # Planning
            Setting(
                "workers",
                "int",
                1,
                "",
                "processes slicing and rasterising layers, this one included (0 = min(CPU "
                "count, 4); 1 = this one only; at most the CPU count)",
                0,
                64,
            ),
            # SL1 metadata and statistics
            Setting(
                "area_fill",
                "float",
                50.0,
                "%",
                "layers lit over this share of the display count as slow (SL1 numSlow)",
                0.0,
                100.0,
            ),
            Setting("printer_model", "str", "LIPRO-DLP", "", "SL1 config.ini printerModel"),
            Setting("printer_variant", "str", "default", "", "SL1 config.ini printerVariant"),
            Setting("printer_profile", "str", "Generic DLP", "", "SL1 config.ini printerProfile"),
            Setting("print_profile", "str", "0.05 Normal", "", "SL1 config.ini printProfile"),
            Setting("material_name", "str", "Generic resin", "", "SL1 config.ini materialName"),
        ]
    )
)


def pixel_pitch(settings) -> tuple[float, float]:
    """(width, height) of one pixel on the build plate in mm, before ``image_rotate``."""
    px = float(settings.pixel_size)
    return px, float(settings.pixel_size_y) or px
