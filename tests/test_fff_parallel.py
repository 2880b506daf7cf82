"""fff planning in worker processes (setting ``workers``): same output, bounded, cancellable."""

import os
import subprocess
import sys
import threading
import time
from multiprocessing import resource_tracker
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from lipro_fff import planner, schedule
from meshes import box

from lipro_core import model as model_mod
from lipro_core import plugins, profiles
from lipro_core.errors import LiproError, SettingsError
from lipro_core.model import Component, Model

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fff():
    return plugins.technology("fff")


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(schedule, "CHUNK", 5)  # many tasks, even on a small model


@pytest.fixture
def pools(monkeypatch):
    """How many times plan() went to worker processes."""
    calls = []
    real = schedule.parallel_features

    def spy(*args, **kwargs):
        calls.append(args[-1])
        return real(*args, **kwargs)

    monkeypatch.setattr(schedule, "parallel_features", spy)
    return calls


def children() -> set[int]:
    """Live child processes of this one (not multiprocessing's resource tracker).

    Tests compare against the set before they start: other tests may leave
    children of their own (model loaders) running for a while.
    """
    me, tracker = os.getpid(), getattr(resource_tracker._resource_tracker, "_pid", None)
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == me and fields[0] != "Z" and int(entry) != tracker:
                out.add(int(entry))
    return out


def assert_same(a, b):
    assert [p.index for p in a] == [p.index for p in b]
    for x, y in zip(a, b, strict=True):
        assert x.gcode == y.gcode
        assert (x.z, x.height, x.time, x.material) == (y.z, y.height, y.time, y.material)
        assert x.info["filament_length"] == y.info["filament_length"]
        assert x.info["mass"] == y.info["mass"]
        assert len(x.paths) == len(y.paths)
        for p, q in zip(x.paths, y.paths, strict=True):
            assert (p.kind, p.width, p.height, p.speed, p.closed) == (
                q.kind,
                q.width,
                q.height,
                q.speed,
                q.closed,
            )
            assert np.array_equal(p.points, q.points)
        sx, sy = x.info["section"], y.info["section"]
        assert sx.area == sy.area and len(sx.expolygons) == len(sy.expolygons)


def stepped_wall() -> Model:
    """A 20 mm plate, a 1.2 mm wall on it (gap fill) and a zone with its own density."""
    plate = Component(box(100, 100, 0, 120, 120, 3))
    wall = Component(box(100, 100, 3, 101.2, 120, 6))
    block = Component(box(110, 100, 3, 120, 110, 6), settings={"infill_density": 60.0})
    return Model((plate, wall, block))


def test_small_model_with_skins_gap_fill_and_zones_is_identical(fff, small_chunks, pools):
    base = ["perimeters=2", "top_layers=3", "bottom_layers=2"]
    one = profiles.resolve(fff, overrides=[*base, "workers=1"])
    two = profiles.resolve(fff, overrides=[*base, "workers=2"])
    model, before = stepped_wall(), children()
    serial = list(fff.start(model, one).plan())
    parallel = list(fff.start(model, two).plan())
    kinds = {p.kind for plan in serial for p in plan.paths}
    assert {"gap_fill", "top_skin", "bottom_skin", "solid_infill", "infill"} <= kinds
    assert len(serial) == 30
    assert_same(serial, parallel)
    assert pools == [2]
    assert children() - before == set()


def test_impeller_band_is_identical(fff, small_chunks, pools):
    one = profiles.resolve(fff, "ultimaker2go", ["workers=1"])
    two = profiles.resolve(fff, "ultimaker2go", ["workers=2"])
    m = model_mod.load(ROOT / "examples" / "impeller.p3d")
    lo, hi = m.bounds
    m = m.translated(60 - (lo[0] + hi[0]) / 2, 60 - (lo[1] + hi[1]) / 2, -lo[2])
    band = range(100, 125)
    assert_same(list(fff.start(m, one).plan(band)), list(fff.start(m, two).plan(band)))
    assert pools == [2]


def test_closing_early_from_a_thread_leaves_no_processes(fff, small_chunks):
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    seen: dict[str, object] = {}
    before = children()

    def consume():  # the runner plans on a worker thread
        gen = fff.start(Model((Component(box(100, 100, 0, 120, 120, 10)),)), s).plan()
        seen["first"] = [next(gen).index for _ in range(7)]
        seen["running"] = len(children() - before)
        gen.close()
        seen["after"] = children() - before

    t = threading.Thread(target=consume)
    t.start()
    t.join(60)
    assert not t.is_alive()
    assert seen["first"] == list(range(7))
    assert seen["running"] == 1  # workers=2: this process and one spawned
    assert seen["after"] == set()


def test_workers_setting(fff):
    assert schedule.worker_count(profiles.resolve(fff, overrides=["workers=1"])) == 1
    cpus = os.cpu_count() or 1
    assert schedule.worker_count(profiles.resolve(fff, overrides=["workers=3"])) == min(3, cpus)
    assert schedule.worker_count(profiles.resolve(fff, overrides=["workers=64"])) == cpus
    assert schedule.worker_count(profiles.resolve(fff)) == min(2, cpus)  # the default
    auto = schedule.worker_count(profiles.resolve(fff, overrides=["workers=0"]))
    assert auto == min(os.cpu_count() or 1, 4)
    with pytest.raises(SettingsError, match="workers"):
        profiles.resolve(fff, overrides=["workers=-1"])


def test_a_section_hook_keeps_planning_in_process(fff, small_chunks, pools, monkeypatch):
    monkeypatch.setattr(planner, "has_hook", lambda name: True)
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    before = children()
    gen = fff.start(Model((Component(box(100, 100, 0, 120, 120, 10)),)), s).plan()
    assert [next(gen).index for _ in range(12)] == list(range(12))
    assert children() - before == set() and pools == []
    gen.close()


def test_the_gcode_header_does_not_record_workers(fff):
    model = stepped_wall()
    one = profiles.resolve(fff, overrides=["workers=1"])
    two = profiles.resolve(fff, overrides=["workers=2"])
    assert fff.start(model, one).prologue() == fff.start(model, two).prologue()
    assert fff.start(model, one).resume_prologue(3) == fff.start(model, two).resume_prologue(3)
    assert not any("workers" in line for line in fff.start(model, two).prologue())
    assert ";  perimeters = 3" in fff.start(model, two).prologue()  # generic-marlin


def test_this_process_plans_tasks_while_the_workers_are_busy(fff, small_chunks, monkeypatch):
    from lipro_fff import workers

    taken = []  # the tasks the (only) worker took, in order

    class SlowWorker:  # plans in this process, but only once this process has moved on
        def __init__(self, model, settings):
            from lipro_fff.technology import FFFTechnology

            self.slicer = FFFTechnology().start(model, settings).slicer
            self.settings = settings

        def plan(self, layers):
            taken.append((layers.start, layers.stop))
            works = list(planner.layer_features(self.slicer, self.settings, layers))
            time.sleep(0.5)
            return works, []

        def close(self):
            pass

    monkeypatch.setattr(workers, "Worker", SlowWorker)
    base = ["perimeters=2", "top_layers=3", "bottom_layers=2"]
    serial = list(
        fff.start(stepped_wall(), profiles.resolve(fff, overrides=[*base, "workers=1"])).plan()
    )
    two = profiles.resolve(fff, overrides=[*base, "workers=2"])
    assert_same(serial, list(fff.start(stepped_wall(), two).plan()))
    # 30 layers in 13 tasks: task 0 here; the worker takes 1 and sleeps; meanwhile this
    # process plans the free ones within reach itself, so the worker gets under half
    assert taken[0] == (5, 10)
    assert 1 <= len(taken) <= 6


def test_each_process_goes_on_with_the_task_after_its_own(monkeypatch):
    """The worker's tasks follow each other (its Window slides on); this process, while
    the worker has the task it needs, plans the highest free one within reach."""
    from lipro_fff import workers

    log, first, release, second = [], threading.Event(), threading.Event(), threading.Event()

    class HeldWorker:  # task 1 waits until this process has taken a task of its own
        def __init__(self, model, settings):
            pass

        def plan(self, layers):
            log.append(("worker", layers.start))
            if layers.start == 1:
                first.set()
                assert release.wait(10)
            else:
                second.set()
            return [layers.start], []

        def close(self):
            pass

    def here(layers):
        log.append(("here", layers.start))
        if not release.is_set():
            release.set()
            assert second.wait(10)  # the worker has taken its next task meanwhile
        return [layers.start]

    monkeypatch.setattr(workers, "Worker", HeldWorker)
    tasks = [range(j, j + 1) for j in range(9)]
    pool = workers.Shared(tasks, 1, None, None, ahead=3)
    try:
        assert first.wait(10)  # as plan() starts the pool while task 0 is planned here
        got = [pool.result(j, here) for j in range(1, 9)]
    finally:
        pool.close()
    assert got == [[j] for j in range(1, 9)]
    # task 1 at the worker; this process takes 4 (the highest below 1 + ahead + 1) and,
    # meanwhile, the worker goes on with 2, not with the lowest free task after its own
    assert log[:3] == [("worker", 1), ("here", 4), ("worker", 2)]
    assert sorted(j for _, j in log) == list(range(1, 9))  # each task planned once
    mine = [j for who, j in log if who == "worker"]
    assert mine[:3] == [1, 2, 3]  # then 3: 4 is this process's


def test_tasks_get_smaller_towards_the_end_and_cover_every_layer():
    sizes = [len(t) for t in schedule.tasks(range(399), 40, 2)]
    assert sizes == [40] * 6 + [39, 30, 22, 17, 12, 10, 10, 10, 9]
    odd = schedule.tasks(range(3, 50, 2), 5, 2)
    assert [k for t in odd for k in t] == list(range(3, 50, 2))


def test_a_plain_script_needs_no_main_guard(tmp_path):
    # workers are `python -m lipro_fff.workers`, not multiprocessing children: they never
    # import the caller's script, so one without `if __name__ == "__main__":` plans fine
    script = tmp_path / "plan.py"
    script.write_text(
        "from lipro_core import model, plugins, profiles\n"
        "fff = plugins.technology('fff')\n"
        f"m = model.load({str(ROOT / 'examples' / 'cube.p3d')!r})\n"
        "m = m.translated(100, 100, 0)\n"
        "for w in (1, 2):\n"
        "    s = profiles.resolve(fff, overrides=['layer_height=0.05', f'workers={w}'])\n"
        "    print(w, sum(len(p.gcode) for p in fff.start(m, s).plan()))\n"
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    one, two = out.stdout.split("\n")[:2]
    assert one.split()[1] == two.split()[1] and int(one.split()[1]) > 10_000


def test_a_worker_that_dies_stops_the_job_with_one_clear_error(fff, small_chunks, monkeypatch):
    from lipro_fff import workers

    class Doomed(workers.Worker):
        def plan(self, layers):
            self.proc.kill()
            self.proc.wait()
            return super().plan(layers)

    monkeypatch.setattr(workers, "Worker", Doomed)
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    with pytest.raises(LiproError, match="worker process stopped unexpectedly .*workers=1"):
        list(fff.start(stepped_wall(), s).plan())


def test_a_module_in_the_current_folder_does_not_shadow_the_workers_imports(
    fff, small_chunks, tmp_path, monkeypatch
):
    (tmp_path / "pyclipper.py").write_text("raise ImportError('not the real pyclipper')\n")
    monkeypatch.chdir(tmp_path)  # `python -m` would put it first on the worker's path
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    assert len(list(fff.start(stepped_wall(), s).plan())) == 30  # the worker always has task 1


def test_a_ctrl_c_at_the_terminal_does_not_reach_a_starting_worker():
    # the terminal sends SIGINT to its foreground process group; a worker still importing
    # (before it ignores SIGINT) would print a KeyboardInterrupt traceback under lipro's
    # one-sentence "stopped by Ctrl-C"
    from lipro_fff import workers

    w = workers.Worker(stepped_wall(), {})
    try:
        assert os.getpgid(w.proc.pid) == w.proc.pid != os.getpgid(0)
    finally:
        w.close()


def test_an_error_in_a_worker_is_raised_here_as_it_was(fff):
    from lipro_fff import workers

    w = workers.Worker(stepped_wall(), {"layer_height": 0.2})  # settings missing for planning
    try:
        with pytest.raises(KeyError):
            w.plan(range(0, 3))
    finally:
        w.close()
    assert w.proc.returncode is not None


def open_box() -> Model:
    """A plate and a box without its x = 115 wall: every cut of the box has an open chain."""
    from lipro_core.geometry.mesh import Mesh

    b = box(105, 105, 0, 115, 115, 6)
    side = np.all(np.isclose(b.vertices[b.faces][:, :, 0], 115), axis=1)
    return Model(
        (Component(box(100, 100, 0, 120, 120, 6)), Component(Mesh(b.vertices, b.faces[~side])))
    )


def test_closing_the_plan_closes_the_workers_pipes(fff, small_chunks, monkeypatch):
    from lipro_fff import workers

    started = []

    class Spied(workers.Worker):
        def __init__(self, model, settings):
            super().__init__(model, settings)
            started.append(self)

    monkeypatch.setattr(workers, "Worker", Spied)
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    assert len(list(fff.start(stepped_wall(), s).plan())) == 30
    gen = fff.start(stepped_wall(), s).plan()
    assert [next(gen).index for _ in range(7)] == list(range(7))
    gen.close()
    assert len(started) == 2
    assert all(w.proc.stdin.closed and w.proc.stdout.closed for w in started)


def test_a_workers_warning_is_issued_in_the_consumers_thread_with_its_layers(
    fff, small_chunks, monkeypatch
):
    import warnings

    from lipro_core.section import OpenMeshWarning

    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    first = [len(t) for t in schedule.tasks(range(30), 5, 2)][0]  # task 0's layers, here
    got, seen = [], []

    def show(message, category, *args, **kwargs):
        got.append((threading.current_thread(), category, len(seen)))

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        monkeypatch.setattr(warnings, "showwarning", show)
        for plan in fff.start(open_box(), s).plan():
            seen.append(plan.index)
    assert len(seen) == 30
    # one from this process's slicer (layer 0), one from the worker's, which always has
    # task 1: issued here, in this thread, when task 1's layers are handed on
    me = threading.current_thread()
    assert got == [(me, OpenMeshWarning, 0), (me, OpenMeshWarning, first)]


def test_an_error_in_a_later_task_comes_after_the_layers_before_it(fff, small_chunks, monkeypatch):
    from lipro_fff import workers

    real = planner.layer_features

    def failing(slicer, settings, todo, *args, **kwargs):
        if 17 in todo:
            raise ValueError("layer 17")
        return real(slicer, settings, todo, *args, **kwargs)

    class SlowWorker:  # in this process, slowly: this process plans the later tasks
        def __init__(self, model, settings):
            from lipro_fff.technology import FFFTechnology

            self.slicer = FFFTechnology().start(model, settings).slicer
            self.settings = settings

        def plan(self, layers):
            works = list(failing(self.slicer, self.settings, layers))
            time.sleep(0.5)
            return works, []

        def close(self):
            pass

    monkeypatch.setattr(workers, "Worker", SlowWorker)
    monkeypatch.setattr(planner, "layer_features", failing)
    s = profiles.resolve(fff, overrides=["perimeters=2", "workers=2"])
    failed = next(t for t in schedule.tasks(range(30), 5, 2) if 17 in t)
    seen = []
    with pytest.raises(ValueError, match="layer 17"):
        for plan in fff.start(stepped_wall(), s).plan():
            seen.append(plan.index)
    assert seen == list(range(failed.start))


class TwoArgs(Exception):  # pickles, but unpickling calls TwoArgs("1 and 2"): TypeError
    def __init__(self, a, b):
        super().__init__(f"{a} and {b}")


def test_an_exception_that_does_not_unpickle_comes_back_as_a_lipro_error(monkeypatch):
    import pickle

    from lipro_fff import workers

    def raising(*args, **kwargs):
        raise TwoArgs(1, 2)

    monkeypatch.setattr(planner, "layer_features", raising)
    job = {"job": SimpleNamespace(slicer=None, kept=None), "settings": {}}
    answer = pickle.loads(pickle.dumps(workers._answer(job, range(3))))
    kind, exc, caught = answer
    assert kind == "error" and caught == []
    assert isinstance(exc, LiproError)
    assert str(exc) == "fff: planning failed in a worker: TwoArgs: 1 and 2"


def test_a_workers_next_task_goes_on_from_its_window_and_regions(fff, monkeypatch):
    """A worker's Job keeps its layers' regions and its skins' Window between tasks: a task
    that follows its last one makes the regions of its new layers only, and its layers are
    those of a plan in one pass."""
    from lipro_fff import workers

    settings = profiles.resolve(fff, overrides=["perimeters=2", "top_layers=3", "bottom_layers=2"])
    made = []
    real = planner.section_region

    def counted(section, *args):
        made.append(section.z)
        return real(section, *args)

    monkeypatch.setattr(planner, "section_region", counted)
    job = {"model": stepped_wall(), "settings": settings}
    first = workers._answer(job, range(0, 5))
    count = len(made)
    second = workers._answer(job, range(5, 10))
    assert first[0] == second[0] == "ok"
    assert count == 8  # layers 0 .. 4 + 3
    assert len(made) - count == 5  # layers 8 .. 12: 3 .. 7 are kept
    whole = list(
        planner.layer_features(
            fff.start(stepped_wall(), settings).slicer, settings, range(10), process=False
        )
    )
    for (k, _, a), (j, _, b) in zip(first[1] + second[1], whole, strict=True):
        assert k == j and len(a.rings) == len(b.rings) and len(a.lines) == len(b.lines)
        for (_, p), (_, q) in zip(a.rings, b.rings, strict=True):
            np.testing.assert_array_equal(p, q)
        for x, y in zip(a.lines, b.lines, strict=True):
            np.testing.assert_array_equal(x[1], y[1])
