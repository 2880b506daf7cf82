"""``sim:?realtime=1`` reaches the virtual projector through the hook and is no printer fault."""

import pytest
from lipro_sim.faults import Faults

from lipro_core import plugins
from lipro_core.errors import SettingsError
from lipro_core.profiles import resolve


@pytest.fixture
def dlp_settings():
    return resolve(plugins.technology("dlp"))


@pytest.mark.parametrize(
    ("target", "realtime"),
    [("sim", False), ("sim:?realtime=1", True), ("sim:?realtime=0&lost_ok=5", False)],
)
def test_the_display_hook_passes_the_realtime_flag(dlp_settings, target, realtime):
    display = plugins.manager().hook.lipro_open_display(target=target, settings=dlp_settings)
    assert display.realtime is realtime
    assert tuple(display.size) == (1920, 1080)


def test_realtime_is_not_read_as_a_printer_fault():
    assert Faults.from_query("realtime=1&lost_ok=5") == Faults(lost_ok=5)
    with pytest.raises(SettingsError, match="unknown sim printer fault 'realtimes'"):
        Faults.from_query("realtimes=1")
