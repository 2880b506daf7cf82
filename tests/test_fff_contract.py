"""The fff technology passes the core's plugin contract kit."""

from lipro_core.testing.contract import TechnologyContract


class TestFffContract(TechnologyContract):
    technology_name = "fff"
