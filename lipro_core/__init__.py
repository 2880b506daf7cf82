"""LIPRO core: geometry for P3D scripts, direct slicing, and the plugin framework.

A P3D script starts with ``from lipro_core import *`` and gets the script namespace of
``lipro_core.p3d`` (the paper's library, documented in docs/p3d-geometry.md) and
``LIPRO``, that module itself. A plugin imports its names from ``lipro_core.plugin``
(docs/plugin-guide.md). Importing lipro_core imports no technology plugin.
"""

from lipro_core import p3d
from lipro_core import p3d as LIPRO  # noqa: N812 - the scripts' name for the namespace
from lipro_core.p3d import *  # noqa: F403

__version__ = "0.1.0"
__all__ = [*p3d.__all__, "LIPRO"]  # noqa: PLE0604
