"""lipro-hello: a minimal LIPRO technology plugin.

It provides the technology ``hello`` (each layer's Section as closed outline
paths) and the sink ``outline`` that writes them to a text file. LIPRO finds
this module through the ``lipro`` entry point in pyproject.toml.
"""

from lipro_core.plugin import hookimpl


@hookimpl
def lipro_technologies():
    from lipro_hello.outline import OutlineTechnology

    return [OutlineTechnology()]


@hookimpl
def lipro_sinks():
    from lipro_hello.outline import OutlineSink

    return [OutlineSink]
