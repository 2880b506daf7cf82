"""The contract kit run against the kit's own minimal ``box`` technology."""

import pytest

from lipro_core.testing import TechnologyContract, installed
from lipro_core.testing.box import box_plugin


class TestBoxContract(TechnologyContract):
    technology_name = "box"

    @pytest.fixture(autouse=True)
    def _installed(self):
        with installed(box_plugin, "box", "lipro-box", "1.0"):
            yield
