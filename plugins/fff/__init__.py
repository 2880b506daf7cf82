"""LIPRO fff technology plugin: the paper's FFF path-planning agent (section III.C)."""

from lipro_core.plugin import hookimpl


@hookimpl
def lipro_technologies():
    from lipro_fff.technology import FFFTechnology

    return [FFFTechnology()]
