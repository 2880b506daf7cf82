"""The core's own sinks, registered like any plugin's. PLACEHOLDER: issue 4."""

from lipro_core.hookspecs import hookimpl


@hookimpl
def lipro_sinks():
    return []
