"""LIPRO web plugin: ``lipro serve``, the print server (HTTP API, jobs, OctoPrint subset).

The hook imports the command module only; the server and its web stack load when it runs.
"""

from __future__ import annotations

from lipro_core.plugin import hookimpl


@hookimpl
def lipro_add_commands(subparsers):
    from lipro_web import commands

    commands.add(subparsers)
