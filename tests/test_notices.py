"""Warnings for people (lipro_core.notices): one line each, once per job, none with -q."""

from __future__ import annotations

import io
import threading
import warnings

from lipro_core.geometry.mesh import MeshWarning
from lipro_core.notices import shown


def test_each_warning_is_one_line_once_without_a_source_line():
    out = io.StringIO()
    with shown(stream=out) as seen:
        for _ in range(3):
            warnings.warn("part.stl: repaired: 1 face flipped", MeshWarning, stacklevel=1)
        warnings.warn("two\nlines", UserWarning, stacklevel=1)
        worker = threading.Thread(target=lambda: warnings.warn("from a thread", stacklevel=1))
        worker.start()
        worker.join()
    assert out.getvalue() == (
        "lipro: warning: part.stl: repaired: 1 face flipped\n"
        "lipro: warning: two\n"
        "lipro: warning: from a thread\n"
    )
    assert seen == {"part.stl: repaired: 1 face flipped", "two", "from a thread"}


def test_quiet_shows_nothing_and_a_new_job_shows_again():
    out = io.StringIO()
    with shown(quiet=True, stream=out):
        warnings.warn("hidden", UserWarning, stacklevel=1)
    assert out.getvalue() == ""
    for _ in range(2):  # two jobs in one process: each shows it
        with shown(stream=out):
            warnings.warn("again", UserWarning, stacklevel=1)
    assert out.getvalue() == "lipro: warning: again\n" * 2
