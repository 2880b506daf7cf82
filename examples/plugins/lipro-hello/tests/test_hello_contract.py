"""lipro-hello passes LIPRO's technology contract (run once the package is installed)."""

from lipro_core.testing import TechnologyContract


class TestHello(TechnologyContract):
    technology_name = "hello"
