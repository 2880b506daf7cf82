"""DLP planning in worker processes (``workers`` > 1): the same plans as in one process.

The model is test_dlp_supports' ball beside a base: the ball is an island from layer 100
(its lowest point at z = 5 mm, 0.05 mm layers), so with tasks of 10 layers an island
starts exactly on a task's first layer, whose layer below the task's process slices again.
"""

from __future__ import annotations

import numpy as np
import pytest
from lipro_dlp import workers
from test_dlp_supports import BALL, SMALL

from lipro_core import profiles
from lipro_core.errors import LiproError
from lipro_core.model import load
from lipro_core.plugins import technology


def start(tmp_path, *settings):
    (tmp_path / "ball.p3d").write_text(BALL)
    tech = technology("dlp")
    s = profiles.resolve(tech, overrides=[*SMALL, *settings])
    return tech.start(load(str(tmp_path / "ball.p3d")), s)


@pytest.fixture
def spied(monkeypatch):
    """Tasks of 10 layers; the list of the layer ranges worker processes answered."""
    monkeypatch.setattr(workers, "CHUNK", 10)
    done: list[range] = []
    call = workers.Worker.__call__

    def counted(self, task):
        out = call(self, task)
        done.append(task[0])
        return out

    monkeypatch.setattr(workers.Worker, "__call__", counted)
    return done


@pytest.mark.parametrize(
    ("extra", "islands"),
    [([], [100]), (["supports=true", "pad_layers=4", "antialias=4"], [])],
)
def test_workers_give_the_plans_of_one_process(tmp_path, spied, extra, islands):
    """Without supports the ball is an island at layer 100, a task's first; with them it
    rests on its column (the cured layer below, part and supports), so none is found."""
    one = list(start(tmp_path, "workers=1", *extra).plan())
    two = list(start(tmp_path, "workers=2", *extra).plan())
    assert len(one) == len(two) == 220
    assert spied and all(len(r) == 10 and r.start % 10 == 0 for r in spied)
    for a, b in zip(one, two, strict=True):
        assert a.index == b.index and a.z == b.z and a.exposure == b.exposure
        assert np.array_equal(a.image, b.image)
        assert a.info == b.info and a.time == b.time and a.material == b.material
    first = [p.index for p in two if "islands" in p.info]
    assert first == islands


def test_a_part_of_the_layers_and_the_bare_layer_below_its_first(tmp_path, spied):
    one = list(start(tmp_path, "workers=1").plan(range(100, 160)))
    two = list(start(tmp_path, "workers=2").plan(range(100, 160)))
    assert [p.index for p in two] == list(range(100, 160))
    assert [p.info for p in one] == [p.info for p in two]
    assert "islands" in two[0].info
    assert all(np.array_equal(a.image, b.image) for a, b in zip(one, two, strict=True))


def test_tasks_are_bounded_by_layers_and_pixels():
    s = {"resolution_x": 2560, "resolution_y": 1440}
    assert workers.tasks(range(5, 40), s) == [range(5, 21), range(21, 37), range(37, 40)]
    assert workers.tasks(range(3), {"resolution_x": 11520, "resolution_y": 5120}) == [
        range(0, 1),
        range(1, 2),
        range(2, 3),
    ]
    assert workers.tasks(range(40), {"resolution_x": 500, "resolution_y": 300})[1] == range(16, 32)


def test_a_worker_that_dies_stops_the_job_with_one_sentence(tmp_path, monkeypatch):
    monkeypatch.setattr(workers, "CHUNK", 10)
    call = workers.Worker.__call__

    def killed(self, task):
        self.proc.kill()
        self.proc.wait()
        return call(self, task)

    monkeypatch.setattr(workers.Worker, "__call__", killed)
    with pytest.raises(LiproError, match=r"dlp: a worker process stopped unexpectedly \(exit "
                       r"code -9\); set workers=1 to slice in this process only"):  # fmt: skip
        list(start(tmp_path, "workers=2").plan())


def test_closing_the_plan_ends_the_workers(tmp_path, monkeypatch):
    monkeypatch.setattr(workers, "CHUNK", 10)
    made: list[workers.Worker] = []
    init = workers.Worker.__init__

    def kept(self, job):
        init(self, job)
        made.append(self)

    monkeypatch.setattr(workers.Worker, "__init__", kept)
    plans = start(tmp_path, "workers=2").plan()
    assert next(plans).index == 0
    plans.close()
    assert len(made) == 1 and made[0].proc.poll() is not None


def test_a_short_job_starts_no_process(tmp_path, spied, monkeypatch):
    monkeypatch.setattr(workers, "Worker", None)  # would fail if called
    plans = list(start(tmp_path, "workers=2").plan(range(0, 20)))
    assert [p.index for p in plans] == list(range(20))


def test_worker_count_follows_the_setting_and_the_cpus(monkeypatch):
    monkeypatch.setattr(workers.os, "cpu_count", lambda: 2)
    assert [workers.worker_count({"workers": n}) for n in (0, 1, 2, 8)] == [2, 1, 2, 2]
    monkeypatch.setattr(workers.os, "cpu_count", lambda: 8)
    assert workers.worker_count({"workers": 0}) == 4


def test_the_workers_end_with_lipro_when_it_is_killed(tmp_path):
    import signal
    import subprocess

    from test_lifeline import EXAMPLES, LIPRO, _kill_and_check, _wait_for_children

    model = str(EXAMPLES / "impeller.p3d")
    args = [LIPRO, "run", "--tech", "dlp", model, "--profile", "prusa-sl1", "-q",
            "-D", "diameter=50", "-D", "height=24", "--set", "workers=2",
            "-o", str(tmp_path / "out.sl1")]  # fmt: skip
    with open(tmp_path / "stderr", "w") as err:
        proc = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=err)
    kids = _wait_for_children(proc, 1, "lipro_dlp.workers")
    assert proc.poll() is None, "the job finished before the signal; use a longer model"
    _kill_and_check(proc, kids, signal.SIGKILL)
