"""The plugin contract kit: tests every technology must pass, and helpers to write them.

A third-party package runs the whole contract against its technology with::

    from lipro_core.testing import TechnologyContract

    class TestMyTech(TechnologyContract):
        technology_name = "mytech"

Helpers: ``cube_model()`` (a small real Model), ``installed()`` (make a plugin
object appear as an installed ``lipro`` entry point, for tests), and
``RecordingSink`` (a sink that keeps everything it is given), ``HookSet`` (a plugin of
hook functions given as keywords), ``count_slicers(monkeypatch)`` (the Slicers a run builds).
"""

from lipro_core.testing.helpers import (
    HookSet,
    RecordingSink,
    box_mesh,
    count_slicers,
    cube_model,
    installed,
)

__all__ = [
    "HookSet",
    "RecordingSink",
    "TechnologyContract",
    "box_mesh",
    "count_slicers",
    "cube_model",
    "installed",
]


def __getattr__(name: str):
    # The contract imports pytest; load it only when asked for.
    if name == "TechnologyContract":
        from lipro_core.testing.contract import TechnologyContract

        return TechnologyContract
    raise AttributeError(name)
