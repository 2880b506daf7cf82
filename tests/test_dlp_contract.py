"""The dlp technology passes the core's plugin contract kit (a small cube, default profile)."""

from lipro_core.testing.contract import TechnologyContract


class TestDlpContract(TechnologyContract):
    technology_name = "dlp"
    overrides = ("layer_height=0.2", "first_layer_height=0.2")
