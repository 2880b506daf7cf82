"""``lipro export``: the finished solid of a model as an STL or 3MF file (lipro_core.solid)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def cmd_export(args: argparse.Namespace) -> int:
    from lipro_core import runner, solid
    from lipro_core.cli import job_options
    from lipro_core.output import print_summary

    opts = job_options(args)
    output = args.output or Path(args.model).stem + ".stl"
    solid.export_format(output)  # a bad suffix fails before the script runs
    if args.tech:
        model = runner.setup(args.model, args.tech, **opts).model
    else:
        from lipro_core import model as model_mod

        model = solid.centred(model_mod.load(args.model, opts["params"]))
    mesh = solid.solid(model)
    solid.export(mesh, output, Path(args.model).stem)
    if not getattr(args, "quiet", False):
        size = mesh.bounds[1] - mesh.bounds[0]
        print_summary(
            {
                "output": str(output),
                "triangles": len(mesh.faces),
                "size": " x ".join(f"{v:.2f}" for v in size) + " mm",
                "volume_mm3": round(mesh.volume, 2),
            }
        )
    return 0


def add_command(command: Any) -> None:
    """Register ``lipro export`` with the CLI's ``command(name, func, help, description)``."""
    from lipro_core.cli import add_job_options

    p = command(
        "export",
        cmd_export,
        "write a model's finished solid as STL or 3MF",
        "Combine MODEL's components by their Boolean operations into one solid (a 3D mesh "
        "Boolean, for display and export only: slicing stays direct) and write it as a binary "
        "STL or a 3MF file (millimetres). The part stands on z = 0, centred on the origin, or "
        "placed in the build volume as --tech (with --profile/--set) places it.",
    )
    p.add_argument("model", metavar="MODEL", help="a .p3d script or an .stl file")
    p.add_argument(
        "-o", "--output", metavar="FILE", help="part.stl or part.3mf (default MODEL-STEM.stl)"
    )
    p.add_argument("--tech", metavar="TECH", help="place the part as this technology does")
    add_job_options(p)
