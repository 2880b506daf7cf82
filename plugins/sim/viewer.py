"""``lipro view``: the paper's "simple 2D geometric viewer" — step through a model's layers.

``LayerSource`` plans single layers on demand (any technology: paths and the Section for
FFF-like ones, the bitmap for DLP, the deposition map for sim) and draws them with
``lipro_sim.preview``; ``Viewer`` shows them in a pygame window. Keys: Right/Up next
layer, Left/Down previous, PgUp/PgDn ten up/down, Home/End first/last, Q/Esc quit.
"""

from __future__ import annotations

import argparse
import os
from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from lipro_core.display import init_video, shows_nothing
from lipro_core.plugin import LiproError, SettingsError

if TYPE_CHECKING:
    from PIL import Image as PILImage

    from lipro_core.plugin import Job, LayerPlan, Section

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no banner when pygame is imported

#: Layers kept planned while stepping back and forth.
CACHE = 32


class LayerSource:
    """One model's layers for one technology, planned one at a time and cached."""

    def __init__(self, job: Job, name: str = ""):
        self.job = job
        self.technology = job.technology
        self.settings = job.settings
        self.model = job.model
        self.count = job.layer_count
        self.name = name
        self._plans: OrderedDict[int, LayerPlan] = OrderedDict()
        bounds = getattr(job.model, "bounds", None)
        self.bounds = None
        if bounds is not None:
            (x0, y0), (x1, y1) = bounds[0][:2], bounds[1][:2]
            self.bounds = (x0 - 1.0, y0 - 1.0, x1 + 1.0, y1 + 1.0)

    @classmethod
    def open(
        cls,
        model_path: str,
        tech: str = "fff",
        params: dict | None = None,
        profile: str | None = None,
        overrides: Sequence[str] = (),
    ) -> LayerSource:
        """Load, resolve settings and place the model as ``lipro run`` does."""
        from pathlib import Path

        from lipro_core import runner

        return cls(
            runner.setup(model_path, tech, params, profile, overrides).job, Path(model_path).name
        )

    def check_index(self, k: int) -> int:
        if not 0 <= k < self.count:
            raise SettingsError(
                f"--layer {k}: the model has {self.count} layers (0 to {self.count - 1})"
            )
        return k

    def layer_at(self, z: float) -> int:
        """The layer whose slab [bottom, top] holds height ``z``; outside the layers
        (below 0 or above the last layer's top) is a SettingsError naming the z range."""
        layers = self.job.layers
        first, step = layers.first_layer_height, layers.layer_height
        top = layers.top(self.count - 1)
        if not -1e-9 <= z <= top + 1e-9:
            raise SettingsError(
                f"--z {z:g}: the model's {self.count} layers span z = 0 to {top:g} mm"
            )
        k = 0 if z <= first else int(-(-(z - first - 1e-9) // step))
        return min(k, self.count - 1)

    def plan(self, k: int) -> LayerPlan:
        if k in self._plans:
            self._plans.move_to_end(k)
            return self._plans[k]
        layer = self.job.layer(k)
        self._plans[k] = layer
        while len(self._plans) > CACHE:
            self._plans.popitem(last=False)
        return layer

    def section(self, k: int) -> Section | None:
        """The layer's Section: the one the plan carries (``info["section"]``), else the
        Job's Slicer's."""
        found = self.plan(k).info.get("section")
        if found is not None:
            return found
        return self.job.slicer.section(k)

    def picture(self, k: int, size: int = 800) -> PILImage.Image:
        """The preview of layer ``k``: the bitmap for DLP, the deposition map for sim,
        section and paths otherwise."""
        from lipro_sim import preview

        layer = self.plan(k)
        caption = {
            "index": k,
            "z": layer.z,
            "title": f"{self.name}  {self.technology.name}".strip(),
        }
        if "deposition" in layer.info:
            raster = float(self.settings["raster"])
            return preview.render_deposition(
                self.section(k), layer.paths, raster, max_size=size, **caption
            )
        if layer.image is not None:
            pixel = float(self.settings["pixel_size"])
            return preview.render_bitmap(layer.image, pixel, max_size=size, **caption)
        return preview.render_layer(
            self.section(k), layer.paths, bounds=self.bounds, size=size, **caption
        )

    def sheet(self, n: int = 12, size: int = 320, columns: int = 4) -> PILImage.Image:
        """A contact sheet of ``n`` layers spread over the model."""
        from lipro_sim import preview

        pictures = [self.picture(k, size) for k in preview.sheet_layers(self.count, n)]
        return preview.contact_sheet(pictures, columns)


class Viewer:
    """A pygame window showing one layer at a time; keys step through the layers."""

    def __init__(self, source: LayerSource, start: int = 0, size: int = 800):
        self.source = source
        self.layer = source.check_index(start)
        self.size = size
        self.visited: list[int] = []
        self.screen = None

    def key_target(self, key: int) -> int | None:
        """The layer a key leads to, or None for a key that quits."""
        import pygame

        last = self.source.count - 1
        steps = {
            pygame.K_RIGHT: 1,
            pygame.K_UP: 1,
            pygame.K_LEFT: -1,
            pygame.K_DOWN: -1,
            pygame.K_PAGEUP: 10,
            pygame.K_PAGEDOWN: -10,
        }
        if key in (pygame.K_q, pygame.K_ESCAPE):
            return None
        if key == pygame.K_HOME:
            return 0
        if key == pygame.K_END:
            return last
        return min(max(self.layer + steps.get(key, 0), 0), last)

    def open(self) -> None:
        """Open the window; no screen (SDL fell back to dummy/offscreen) is one LiproError."""
        import pygame

        advice = "use --png FILE or --sheet FILE to write pictures instead"
        try:
            driver = init_video(pygame)
            if shows_nothing(driver):
                raise LiproError(
                    f"no display: SDL's {driver!r} video driver shows no window (no X11, "
                    f"Wayland or console screen found); {advice}"
                )
            self.screen = pygame.display.set_mode((self.size, self.size))
        except pygame.error as exc:
            pygame.display.quit()
            raise LiproError(f"no display: cannot open a viewer window ({exc}); {advice}") from None
        except LiproError:
            pygame.display.quit()
            raise

    def show(self) -> None:
        """Draw the current layer into the window."""
        import pygame

        picture = self.source.picture(self.layer, self.size)
        if self.screen is None or self.screen.get_size() != picture.size:
            self.screen = pygame.display.set_mode(picture.size)
        surface = pygame.image.frombytes(picture.tobytes(), picture.size, "RGB")
        self.screen.blit(surface, (0, 0))
        pygame.display.set_caption(
            f"lipro view {self.source.name}: layer {self.layer} of {self.source.count} "
            "(arrows, PgUp/PgDn, Home/End; Q quits)"
        )
        pygame.display.flip()
        self.visited.append(self.layer)

    def run(self) -> list[int]:
        """Show layers until the window closes or Q/Esc; return the layers shown, in order."""
        import pygame

        if self.screen is None:
            self.open()
        try:
            self.show()
            while True:
                event = pygame.event.wait()
                if event.type == pygame.QUIT:
                    break
                if event.type != pygame.KEYDOWN:
                    continue
                target = self.key_target(event.key)
                if target is None:
                    break
                if target != self.layer:
                    self.layer = target
                    self.show()
        finally:
            pygame.display.quit()
        return self.visited


def _save(picture: PILImage.Image, path: str) -> None:
    try:
        picture.save(path)
    except (OSError, ValueError) as exc:
        raise LiproError(f"cannot write the picture {path}: {exc}") from None


def main(args: argparse.Namespace) -> int:
    from lipro_core.cli import job_options

    source = LayerSource.open(args.model, args.tech, **job_options(args))
    if args.z is not None:
        start = source.layer_at(args.z)
    else:
        start = source.check_index(args.layer if args.layer is not None else 0)
    if args.png or args.sheet:
        if args.png:
            _save(source.picture(start, args.size), args.png)
            print(f"layer {start} of {source.count} -> {args.png}")
        if args.sheet:
            _save(source.sheet(args.sheet_layers), args.sheet)
            print(f"contact sheet of {min(args.sheet_layers, source.count)} layers -> {args.sheet}")
        return 0
    Viewer(source, start, args.size).run()
    return 0


def _at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= {low}")
        return value

    return parse


def add_command(subparsers: Any) -> None:
    """Add ``lipro view`` to the command line."""
    from lipro_core.cli import add_job_options

    p = subparsers.add_parser(
        "view",
        help="step through a model's layers in a 2D viewer, or write layer previews",
        description=(
            "Show each layer's section and tool paths (or DLP bitmap) in a window: Right/Up "
            "next layer, Left/Down previous, PgUp/PgDn ten, Home/End first/last, Q quits. "
            "--png / --sheet write pictures instead."
        ),
    )
    p.add_argument("model", help="a .p3d script or .stl file")
    p.add_argument("--tech", default="fff", help="technology whose layers to show (default fff)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--layer", type=int, help="layer to start at (0 = first)")
    where.add_argument("--z", type=float, help="start at the layer holding this height (mm)")
    p.add_argument("--png", metavar="FILE", help="write the layer's picture instead of a window")
    p.add_argument("--sheet", metavar="FILE", help="write a contact sheet of several layers")
    p.add_argument(
        "--sheet-layers",
        type=_at_least(1),
        default=12,
        metavar="N",
        help="layers on the contact sheet (default 12)",
    )
    p.add_argument(
        "--size", type=_at_least(100), default=800, help="picture size in pixels (default 800)"
    )
    add_job_options(p)
    p.set_defaults(func=main)
