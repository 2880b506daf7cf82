"""Shared test set-up: headless SDL for every pygame test."""

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


@pytest.fixture
def no_display_env():
    """This process's environment without any display (and without LIPRO_ overrides)."""
    gone = ("SDL_VIDEODRIVER", "DISPLAY", "WAYLAND_DISPLAY", "XDG_RUNTIME_DIR")
    return {k: v for k, v in os.environ.items() if k not in gone and not k.startswith("LIPRO_")}
