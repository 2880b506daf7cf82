"""Every hook a LIPRO plugin can implement. Each docstring is the hook's contract.

A plugin is a module (or object) registered through the ``lipro`` entry-point
group; it implements some of these with ``@lipro_core.hookimpl``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pluggy

if TYPE_CHECKING:
    from lipro_core.section import Section
    from lipro_core.settings import Settings
    from lipro_core.technology import Sink, Technology
    from lipro_core.toolpath import LayerPlan

hookspec = pluggy.HookspecMarker("lipro")
hookimpl = pluggy.HookimplMarker("lipro")


@hookspec
def lipro_technologies() -> list[Technology]:
    """Return the Technology instances this plugin provides.

    Each has a unique ``name``; two plugins offering the same name is an
    error reported by ``lipro plugins``. Called once when the plugin manager
    starts; must be cheap (no heavy imports or computation).
    """


@hookspec
def lipro_sinks() -> list[type[Sink]]:
    """Return the Sink classes this plugin provides (files, printers, projectors).

    A sink is chosen by the user: by the suffix of ``-o FILE`` or, with
    ``--port``, by the technology's ``port_sink`` name.
    """


@hookspec(firstresult=True)
def lipro_open_port(url: str, settings: Settings) -> Any:
    """Open a serial-like connection for ``url`` or return None if it is not yours.

    The object needs pyserial's ``write(bytes)``, ``readline() -> bytes``
    (returning b"" on timeout), ``close()`` and a ``timeout`` attribute.
    The core falls back to ``serial.serial_for_url(url)``; the sim plugin
    answers for ``sim`` and ``sim:...`` URLs.
    """


@hookspec
def lipro_process_section(
    section: Section, technology: Technology, settings: Settings
) -> Section | None:
    """Optionally post-process a layer's Section before it is planned.

    Return a new Section to replace it, or None to leave it. Technologies that
    plan from Sections call it for every layer through
    ``lipro_core.plugins.process_section()``, which chains the implementations
    in pluggy's order (the plugin registered last runs first), each getting
    the previous one's result.
    """


@hookspec
def lipro_process_layer(
    layer: LayerPlan, technology: Technology, settings: Settings
) -> LayerPlan | None:
    """Optionally post-process a LayerPlan before it reaches the sink.

    Return a new LayerPlan to replace it, or None to leave it. Must not move
    anything outside the build volume. The runner calls it for every layer on
    its planning thread, chained like ``lipro_process_section``.
    """


@hookspec(firstresult=True)
def lipro_open_display(target: str, settings: Settings) -> Any:
    """Open a projector display for a DLP job, or return None if ``target`` is not yours.

    ``target`` is the ``--port`` value of the job ("sim" for the sim plugin's
    virtual projector). The display object has ``size`` (width, height) in
    pixels, ``show(image) -> float`` (puts the (H, W) uint8 image on screen and
    returns its ``clock()`` right after the frame is flipped), ``blank()``,
    ``close()``, and optionally ``clock() -> float`` and ``wait(seconds)`` (a real
    display: time.monotonic and time.sleep; the virtual projector advances its own clock,
    so a simulated job costs no real time). Sinks time exposures with them when present.
    The dlp plugin answers last with a pygame full-screen window.
    """


@hookspec
def lipro_add_commands(subparsers: Any) -> None:
    """Add sub-commands to the ``lipro`` command line.

    ``subparsers`` is argparse's sub-parser action. Each added parser must set
    ``func=callable(args) -> int`` with ``set_defaults``; the callable returns
    the exit status and raises LiproError for user errors.
    """
