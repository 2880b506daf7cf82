"""LIPRO fff technology plugin: the paper's FFF path-planning agent (section III.C)."""

from lipro_core.hookspecs import hookimpl


@hookimpl
def lipro_technologies():
    from lipro_fff.technology import FFFTechnology

    return [FFFTechnology()]
