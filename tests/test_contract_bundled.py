"""The contract kit run against every bundled technology (fff, dlp, sim)."""

from lipro_core.testing import TechnologyContract


class TestFffContract(TechnologyContract):
    technology_name = "fff"
    overrides = ("layer_height=0.2", "first_layer_height=0.2")


class TestDlpContract(TechnologyContract):
    technology_name = "dlp"


class TestSimContract(TechnologyContract):
    technology_name = "sim"
    overrides = ("layer_height=0.2", "first_layer_height=0.2")
