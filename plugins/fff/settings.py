"""The fff technology's settings: names, units, defaults (paper Table 2) and ranges."""

from __future__ import annotations

from lipro_fff.patterns import PATTERNS

from lipro_core.plugin import Schema, Setting, Settings, SettingsError, machine_setting

DEFAULT_START_GCODE = """\
M140 S{bed_temperature}
M104 S{first_layer_nozzle_temperature}
M190 S{bed_temperature}
M109 S{first_layer_nozzle_temperature}
G28
G90
M83
G92 E0
G0 Z5 F3000
"""

DEFAULT_END_GCODE = """\
M104 S0
M140 S0
M107
G0 Z{park_z} F600
G0 X0 Y{bed_size_y} F3000
M84
"""


def _s(name, type_, default, unit="", help_="", lo=None, hi=None, choices=None) -> Setting:
    return Setting(name, type_, default, unit, help_, lo, hi, choices)


def line_width(settings: Settings) -> float:
    """The extrusion width in mm: ``line_width``, or 1.125 × nozzle when it is 0 (auto)."""
    w = float(settings["line_width"])
    return w if w > 0 else 1.125 * float(settings["nozzle_diameter"])


def check(settings: Settings) -> None:
    """Raise SettingsError for combinations the ranges alone cannot catch (run once, by
    ``Schema.resolve``)."""
    w = line_width(settings)
    for key in ("layer_height", "first_layer_height"):
        if settings[key] >= w:
            raise SettingsError(
                f"setting {key!r}: {settings[key]} mm must be smaller than the line width "
                f"{w:.3f} mm (set line_width or nozzle_diameter)"
            )
    if len(settings["bed_size"]) != 2:
        raise SettingsError(
            f"setting 'bed_size': {settings['bed_size']!r} must be two numbers [x, y] in mm"
        )
    speeds = ("print_speed", "first_layer_speed", "external_perimeter_speed", "infill_speed")
    for key in ("external_perimeter_speed", "infill_speed"):  # 0 = print_speed
        if 0 < settings[key] < 1:  # slower gives F0 in G-code (whole mm/min)
            raise SettingsError(
                f"setting {key!r}: {settings[key]:g} mm/s is too slow to print; use at least "
                "1 mm/s, or 0 for print_speed"
            )
    for key in (*speeds, "travel_speed", "retract_speed"):
        if settings[key] > settings["max_speed"]:
            raise SettingsError(
                f"setting {key!r}: {settings[key]} mm/s is above max_speed "
                f"{settings['max_speed']} mm/s"
            )
    for key, limit in (
        ("nozzle_temperature", "max_nozzle_temperature"),
        ("first_layer_nozzle_temperature", "max_nozzle_temperature"),
        ("bed_temperature", "max_bed_temperature"),
    ):
        if settings[key] > settings[limit]:
            raise SettingsError(
                f"setting {key!r}: {settings[key]} °C is above {limit} {settings[limit]} °C"
            )


SCHEMA = Schema(
    [
        machine_setting("layer_height", 0.1, 0.01, 1.0, "layer thickness (paper: Δz)"),
        machine_setting("first_layer_height", 0.2, 0.01, 1.0, "thickness of the first layer"),
        _s(
            "line_width",
            "float",
            0.0,
            "mm",
            "extrusion width; 0 = auto, 1.125 × nozzle_diameter",
            0.0,
            3.0,
        ),
        _s("perimeters", "int", 5, "", "number of shells (paper Table 2: 5)", 0, 50),
        _s(
            "shell_thickness",
            "float",
            0.0,
            "mm",
            "shells at least this thick: ceil(thickness / bead spacing) loops (0 = use perimeters)",
            0,
            50,
        ),
        _s("infill_density", "float", 30.0, "%", "sparse infill density (paper: 30 %)", 0, 100),
        _s(
            "infill_angle",
            "float",
            45.0,
            "°",
            "infill direction on even layers; odd layers add 90°",
            -360,
            360,
        ),
        _s(
            "infill_pattern",
            "str",
            "lines",
            "",
            "sparse infill: lines (zig-zag), grid, triangles, honeycomb (hexagonal prism), "
            "gyroid or concentric; solid infill and skins stay lines",
            choices=PATTERNS,
        ),
        _s(
            "infill_overlap",
            "float",
            10.0,
            "%",
            "how far infill reaches into the innermost perimeter, % of line_width",
            0,
            100,
        ),
        _s(
            "fuzzy_skin",
            "bool",
            False,
            "",
            "jitter the outer perimeter's points in the plane for a textured surface",
        ),
        _s(
            "fuzzy_skin_thickness",
            "float",
            0.3,
            "mm",
            "fuzzy skin: a point moves at most this far from the contour (PrusaSlicer: 0.3)",
            0,
            5,
        ),
        _s(
            "fuzzy_skin_point_distance",
            "float",
            0.8,
            "mm",
            "fuzzy skin: mean distance between jittered points (PrusaSlicer: 0.8)",
            0.05,
            50,
        ),
        _s(
            "fuzzy_skin_seed",
            "int",
            0,
            "",
            "fuzzy skin: seed of the jitter (same seed, same G-code)",
            0,
            2**31 - 1,
        ),
        _s(
            "gap_fill",
            "bool",
            True,
            "",
            "a centre line in the gaps between shells too narrow for another one",
        ),
        _s(
            "thin_walls",
            "bool",
            True,
            "",
            "a single centre line in parts too thin for a shell (0.5 × line_width and wider)",
        ),
        _s(
            "min_feature_area",
            "float",
            0.05,
            "mm²",
            "a part too small for any line (a cone's tip) still gets one short bead when its "
            "section is at least this large (0 = never; 0.05: what PrusaSlicer prints)",
            0,
            100,
        ),
        _s(
            "resolution",
            "float",
            0.0125,
            "mm",
            "outlines are simplified this closely before planning (PrusaSlicer: gcode_resolution)",
            0.0001,
            0.5,
        ),
        _s("skirts", "int", 0, "", "loops around the first layer to prime the nozzle", 0, 20),
        _s(
            "skirt_distance",
            "float",
            3.0,
            "mm",
            "gap between the skirt and the part (0 = a brim touching it)",
            0,
            100,
        ),
        _s("top_layers", "int", 6, "", "solid layers under every top surface", 0, 100),
        _s("bottom_layers", "int", 4, "", "solid layers over every bottom surface", 0, 100),
        _s(
            "ensure_vertical_shell_thickness",
            "bool",
            True,
            "",
            "fill solid where a layer within top_layers/bottom_layers has perimeters or "
            "nothing over or under the fill (sloped walls; off: only where it has nothing)",
        ),
        _s(
            "solid_infill_below_area",
            "float",
            70.0,
            "mm²",
            "sparse infill areas smaller than this are filled solid (PrusaSlicer's default)",
            0,
            100000,
        ),
        _s("print_speed", "float", 30.0, "mm/s", "extrusion speed (paper: 1800 mm/min)", 1, 500),
        _s("first_layer_speed", "float", 15.0, "mm/s", "extrusion speed on layer 0", 1, 500),
        _s(
            "external_perimeter_speed",
            "float",
            0.0,
            "mm/s",
            "outermost shell above layer 0 (0 = print_speed; slower looks better)",
            0,
            500,
        ),
        _s("infill_speed", "float", 0.0, "mm/s", "sparse infill (0 = print_speed)", 0, 500),
        _s("travel_speed", "float", 120.0, "mm/s", "speed of non-printing moves", 1, 1000),
        _s("retract_length", "float", 1.0, "mm", "filament pulled back on a retraction", 0, 20),
        _s("retract_speed", "float", 40.0, "mm/s", "filament speed while retracting", 1, 200),
        _s(
            "retract_before_travel",
            "float",
            2.0,
            "mm",
            "travels longer than this always retract (so do travels leaving the part)",
            0,
            1000,
        ),
        _s(
            "retract_layer_change",
            "bool",
            False,
            "",
            "retract on every layer change (off: only when its travel would retract anyway; "
            "PrusaSlicer's default)",
        ),
        _s(
            "combing",
            "bool",
            True,
            "",
            "travels inside the layer's section do not retract, however long; one that "
            "would leave it goes round inside its island (Cura's combing)",
        ),
        _s(
            "combing_max_distance",
            "float",
            0.0,
            "mm",
            "with combing, travels (or routes) longer than this retract anyway (0 = no limit)",
            0,
            10000,
        ),
        _s("z_hop", "float", 0.0, "mm", "lift during retracted travels (0 = off)", 0, 10),
        _s(
            "remaining_times",
            "bool",
            True,
            "",
            "M73 P<percent> R<minutes> progress at each layer of a G-code file "
            "(PrusaSlicer: remaining_times)",
        ),
        _s("nozzle_temperature", "float", 210.0, "°C", "hot-end temperature", 0, 400),
        _s(
            "first_layer_nozzle_temperature",
            "float",
            215.0,
            "°C",
            "hot-end temperature on layer 0",
            0,
            400,
        ),
        _s("bed_temperature", "float", 60.0, "°C", "heated bed temperature (0 = off)", 0, 150),
        _s("fan_speed", "float", 100.0, "%", "part cooling fan", 0, 100),
        _s("fan_from_layer", "int", 1, "", "first layer with the fan on", 0, 100000),
        _s("nozzle_diameter", "float", 0.4, "mm", "nozzle bore (paper: 2ρ = 0.4)", 0.05, 3.0),
        _s("filament_diameter", "float", 1.75, "mm", "filament diameter", 0.5, 5.0),
        _s("filament_density", "float", 1.24, "g/cm³", "for the mass estimate (PLA 1.24)", 0.1, 25),
        _s("bed_size", "list", [220.0, 220.0], "mm", "bed size [x, y]", 1, 10000),
        machine_setting("max_height", 250.0, 1, 10000, "highest reachable z"),
        _s("acceleration", "float", 1000.0, "mm/s²", "for the time estimate", 1, 100000),
        machine_setting("max_speed", 300.0, 1, 10000, "the printer guard refuses faster moves"),
        machine_setting(
            "max_nozzle_temperature", 260.0, 0, 500, "the printer guard refuses hotter M104/M109"
        ),
        machine_setting(
            "max_bed_temperature", 110.0, 0, 200, "the printer guard refuses hotter M140/M190"
        ),
        _s(
            "workers",
            "int",
            2,
            "",
            "processes planning layers, this one included (0 = min(CPU count, 4); "
            "1 = this one only; at most the CPU count)",
            0,
            64,
        ),
        _s(
            "support",
            "str",
            "none",
            "",
            "support material under overhangs: none, buildplate (only what stands on the bed) "
            "or everywhere (on the part too)",
            choices=("none", "buildplate", "everywhere"),
        ),
        _s(
            "support_angle",
            "float",
            45.0,
            "°",
            "overhang threshold from the horizontal: a layer reaching farther than "
            "layer_height / tan(angle) beyond the one below is supported",
            1,
            89,
        ),
        _s("support_density", "float", 15.0, "%", "density of the support lines", 0, 100),
        _s(
            "support_pattern",
            "str",
            "lines",
            "",
            "support lines in one direction (lines) or two (grid)",
            choices=("lines", "grid"),
        ),
        _s(
            "support_z_gap",
            "float",
            0.2,
            "mm",
            "gap between the top of the support and the part (rounded to whole layers)",
            0,
            5,
        ),
        _s("support_xy_gap", "float", 0.6, "mm", "gap between support and part sideways", 0, 10),
        _s(
            "support_interface_layers",
            "int",
            2,
            "",
            "dense layers at the top of the support, right under the part",
            0,
            50,
        ),
        _s("support_line_width", "float", 0.0, "mm", "support bead width (0 = line width)", 0, 3),
        _s(
            "support_bridges",
            "bool",
            True,
            "",
            "support overhangs that rest on the layer below at both ends (bridges) too",
        ),
        _s(
            "spiral_vase",
            "bool",
            False,
            "",
            "above the bottom layers, one outer perimeter as a continuous helix (no infill, "
            "no top); for a part of one island without holes",
        ),
        machine_setting("baudrate", 115200, 300, 4000000, "serial speed with --port"),
        machine_setting(
            "start_gcode",
            DEFAULT_START_GCODE,
            None,
            None,
            "sent before layer 0; {placeholders} are settings (see docs/fff.md)",
        ),
        machine_setting("end_gcode", DEFAULT_END_GCODE, None, None, "sent after the last layer"),
    ],
    checks=(check,),
)
