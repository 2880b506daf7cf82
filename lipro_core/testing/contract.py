"""``TechnologyContract``: the tests every technology plugin must pass.

Subclass it in a test module and name the technology::

    class TestHello(TechnologyContract):
        technology_name = "hello"

Class attributes tune it: ``profile`` and ``overrides`` (the settings used),
``model_size`` (the test cube, mm), ``lookahead`` (how many layers beyond the
one asked for a technology may slice, e.g. for skins). Override
``make_model()`` to test with another model.
"""

from __future__ import annotations

import threading
from typing import Any, ClassVar

import numpy as np
import pytest

from lipro_core import plugins, profiles, runner
from lipro_core.errors import LiproError, MachineError, ModelError, SettingsError
from lipro_core.hookspecs import hookimpl
from lipro_core.job import Job
from lipro_core.settings import Settings
from lipro_core.technology import Technology
from lipro_core.testing.helpers import RecordingSink, cube_model
from lipro_core.toolpath import LayerPlan

OUTPUT_KINDS = frozenset({"gcode", "image", "paths", "deposition"})
SETTING_TYPES = ("int", "float", "bool", "str", "list")


def fingerprint(layer: LayerPlan) -> tuple:
    """Everything a sink could see of a layer, as comparable values."""
    image = None if layer.image is None else (layer.image.shape, layer.image.tobytes())
    paths = tuple(
        (p.kind, p.width, p.height, p.speed, p.closed, np.asarray(p.points, float).tobytes())
        for p in layer.paths
    )
    return (
        layer.index,
        layer.z,
        layer.height,
        tuple(layer.gcode),
        paths,
        image,
        layer.exposure,
        layer.time,
        layer.material,
    )


def _work(layer: LayerPlan) -> tuple:
    """A layer without what depends on where the previous layer ended (travel, G-code)."""
    f = fingerprint(layer)
    return (*f[:3], tuple(p for p in f[4] if p[0] != "travel"), f[5], layer.exposure)


class _Watch:
    """Counts the layers a technology slices or plans, through the Slicer and the hooks."""

    def __init__(self) -> None:
        self.sections: set[int] = set()
        self.layers = 0

    @hookimpl
    def lipro_process_section(self, section, technology, settings):
        self.sections.add(int(section.index))

    @hookimpl
    def lipro_process_layer(self, layer, technology, settings):
        self.layers += 1

    @property
    def furthest(self) -> int:
        """The highest layer index sliced so far (-1: none)."""
        return max(self.sections, default=-1)


class TechnologyContract:
    """Registration, settings schema, laziness, order, determinism, cancellation,
    build volume and clean errors of one technology."""

    technology_name: ClassVar[str] = ""
    profile: ClassVar[str | None] = None
    overrides: ClassVar[tuple[str, ...]] = ()
    model_size: ClassVar[tuple[float, float, float]] = (10.0, 10.0, 4.0)
    lookahead: ClassVar[int] = 12

    # -- fixtures -----------------------------------------------------------

    def make_model(self) -> Any:
        return cube_model(self.model_size, source="contract cube")

    @pytest.fixture
    def technology(self) -> Technology:
        return plugins.technology(self.technology_name)

    @pytest.fixture
    def settings(self, technology: Technology) -> Settings:
        return profiles.resolve(technology, self.profile, self.overrides)

    @pytest.fixture
    def model(self, technology: Technology, settings: Settings) -> Any:
        volume = technology.build_volume(settings)
        return runner.place(self.make_model(), volume, bool(settings["center"]))

    @pytest.fixture
    def job(self, technology: Technology, model: Any, settings: Settings) -> Job:
        return technology.start(model, settings)

    @pytest.fixture
    def watch(self, monkeypatch: pytest.MonkeyPatch):
        """Record which layers get sliced (Slicer.section or the section hook) and planned."""
        w = _Watch()
        pm = plugins.manager()
        pm.register(w, name="lipro-contract-watch")
        try:
            from lipro_core import slicing
        except ImportError:
            slicing = None
        if slicing is not None:
            original = slicing.Slicer.section

            def section(slicer, k):
                w.sections.add(int(k))
                return original(slicer, k)

            monkeypatch.setattr(slicing.Slicer, "section", section)
        yield w
        pm.unregister(name="lipro-contract-watch")

    # -- registration ---------------------------------------------------------

    def test_registered_through_an_entry_point(self, technology):
        regs = {r.technology.name: r for r in plugins.registrations()}
        assert technology.name == self.technology_name, (
            f"expected the technology named {self.technology_name!r}, got {technology.name!r}: "
            "its `name` differs from the contract's `technology_name`"
        )
        assert regs[technology.name].origin.entry_point, "register it in the 'lipro' entry points"
        assert isinstance(technology, Technology), (
            f"expected a Technology subclass, got {type(technology).__name__}"
        )
        assert isinstance(technology.description, str) and technology.description, (
            f"expected a one-line `description`, got {technology.description!r}"
        )

    def test_declares_outputs_and_sinks(self, technology):
        assert technology.outputs and technology.outputs <= OUTPUT_KINDS, (
            f"expected `outputs` to be a non-empty subset of {sorted(OUTPUT_KINDS)}, got "
            f"{sorted(technology.outputs)}"
        )
        assert technology.default_suffix.startswith("."), (
            f"expected `default_suffix` like '.gcode', got {technology.default_suffix!r}"
        )
        sink = runner.choose_sink(technology, output="part" + technology.default_suffix)
        assert sink.needs <= technology.outputs, (
            f"the sink {sink.name!r} needs {sorted(sink.needs)}, but the technology's outputs "
            f"are {sorted(technology.outputs)}"
        )
        if technology.port_sink is not None:
            assert technology.port_sink in plugins.sinks(), (
                f"`port_sink` is {technology.port_sink!r}, but no installed plugin offers a "
                f"sink of that name (installed: {sorted(plugins.sinks())})"
            )

    def test_sinks_refuse_other_technologies(self, technology, tmp_path, model, settings):
        """Each sink of this plugin is offered only for the technologies it declares (its
        ``technologies`` and ``needs``): for another one ``-o`` is refused with one sentence;
        a sink that accepts another technology must take that technology's layer 0."""
        regs = {r.technology.name: r for r in plugins.registrations()}
        mine = regs[technology.name].origin.plugin
        origins = plugins.sink_origins()
        own = [s for n, s in plugins.sinks().items() if origins[n].plugin == mine]
        for sink in own:
            for name, reg in regs.items():
                other = reg.technology
                if name == technology.name or not sink.suffixes:
                    continue
                target = str(tmp_path / f"{name}-part{sink.suffixes[0]}")
                if not sink.accepts(other):
                    with pytest.raises(SettingsError) as refused:
                        chosen = runner.choose_sink(other, output=target)
                        pytest.fail(
                            f"sink {sink.name!r} is for {sink.fit()}, yet -o {target} chose "
                            f"{chosen.name!r} for technology {name!r}"
                        )
                    assert "\n" not in str(refused.value)
                    continue
                self._sink_takes(sink, other, target, technology.name)

    def _sink_takes(self, sink: type, other: Technology, target: str, mine: str) -> None:
        """``sink`` accepts ``other``: it must write other's layer 0 or refuse it cleanly."""
        other_settings = profiles.resolve(other)
        volume = other.build_volume(other_settings)
        placed = runner.place(cube_model(self.model_size), volume, True)
        job = other.start(placed, other_settings)
        instance = sink(target, other, other_settings, placed)
        try:
            instance.open(job.prologue())
            for layer in job.plan(range(0, 1)):
                instance.write(layer)
            instance.close(job.epilogue())
        except LiproError:
            pass  # refused in one sentence: fine
        except Exception as exc:
            pytest.fail(
                f"sink {sink.name!r} is offered for technology {other.name!r} ({sink.fit()}: "
                f"no `technologies` declared, and {other.name!r} makes all it `needs`) but "
                f"crashed on that technology's layer 0 with "
                f"{type(exc).__name__}: {exc}; likely cause: it reads what only this plugin's "
                f"technology makes; declare `technologies = frozenset({{{mine!r}}})`"
            )

    # -- settings -------------------------------------------------------------

    def test_schema_is_valid(self, technology):
        assert technology.settings, "a technology declares its settings"
        for s in technology.settings.values():
            assert s.type in SETTING_TYPES, (
                f"setting {s.name!r}: expected a type in {SETTING_TYPES}, got {s.type!r}"
            )
            assert s.help.strip(), f"setting {s.name!r} has no help line"
            if s.type == "float":
                assert s.unit.strip(), f"setting {s.name!r} has no unit"
            s.check(s.default, "the schema default")
            if s.choices is not None:
                assert s.default in s.choices, (
                    f"setting {s.name!r}: its default {s.default!r} is not one of its choices "
                    f"{s.choices}"
                )
        resolved = set(profiles.resolve(technology))  # with the default profile
        missing = sorted(set(technology.settings) - resolved)
        assert not missing, f"the resolved settings lack {missing}"

    def test_schema_is_enforced(self, technology):
        for s in technology.settings.values():
            if s.type not in ("int", "float", "list"):
                continue
            bad = []
            if s.minimum is not None:
                bad.append(s.minimum - max(1.0, abs(s.minimum)))
            if s.maximum is not None:
                bad.append(s.maximum + max(1.0, abs(s.maximum)))
            for value in bad:
                text = str(int(value)) if s.type == "int" else repr(float(value))
                with pytest.raises(SettingsError, match=s.name):
                    profiles.resolve(technology, self.profile, [f"{s.name}={text}"])
        with pytest.raises(SettingsError, match="no_such_setting"):
            profiles.resolve(technology, self.profile, ["no_such_setting=1"])
        numeric = [s for s in technology.settings.values() if s.type in ("int", "float")]
        if numeric:
            with pytest.raises(SettingsError, match=numeric[0].name):
                profiles.resolve(technology, self.profile, [f"{numeric[0].name}=abc"])

    # -- planning -------------------------------------------------------------

    def _enough_layers(self, job: Job, settings: Settings, want: int = 3) -> int:
        """The job's layer count; a clear failure when the kit's model is too thin for it."""
        n = job.layer_count
        if n < want:
            size = " × ".join(f"{x:g}" for x in self.model_size)
            height = settings.get("layer_height", "?")
            pytest.fail(
                f"expected at least {want} layers, got {n}: the kit's model ({size} mm) gives "
                f"only {n} layer{'s' * (n != 1)} at layer_height={height}; likely cause: the "
                "default layer height of the technology or profile is larger than the model; "
                "set `model_size` or `overrides` on the contract class"
            )
        return n

    def test_layers_come_in_order(self, job, settings):
        n = self._enough_layers(job, settings)
        layers = list(job.plan())
        assert len(layers) == n, f"layer_count says {n} layers, plan() yielded {len(layers)}"
        wrong = [type(x).__name__ for x in layers if not isinstance(x, LayerPlan)]
        assert not wrong, f"plan() must yield LayerPlans, got {wrong[:3]}"
        got = [layer.index for layer in layers]
        assert got == list(range(n)), f"expected layer indices 0 to {n - 1} in order, got {got}"
        z = np.array([layer.z for layer in layers])
        assert np.all(np.diff(z) > 0), f"expected increasing z, got {z.tolist()}"
        flat = [x.index for x in layers if not x.height > 0]
        assert not flat, f"expected every layer height > 0; layers {flat} have none"
        assert z[-1] == pytest.approx(self.model_size[2], abs=max(layers[-1].height, 1e-6)), (
            f"expected the top layer at z={self.model_size[2]:g} (the model's height), got "
            f"{z[-1]:g}"
        )
        part = list(job.plan(range(1, 3)))
        got = [layer.index for layer in part]
        assert got == [1, 2], f"plan(range(1, 3)) must yield layers [1, 2], got {got}"
        # A job that starts at layer 1 may enter it differently (travel, G-code), but the
        # layers themselves are the same.
        assert [_work(layer) for layer in part] == [_work(x) for x in layers[1:3]], (
            "layers 1 and 2 of plan(range(1, 3)) differ from those of plan() in more than "
            "travel and G-code; likely cause: state carried from layer to layer"
        )

    def test_plan_is_lazy(self, job, watch, settings):
        n = self._enough_layers(job, settings, 1)
        gen = job.plan()
        assert iter(gen) is gen, "plan() must return an iterator (a generator), not a list"
        first = next(gen)
        assert first.index == 0, f"the first layer of plan() must be 0, got {first.index}"
        if n > self.lookahead + 1:
            assert watch.furthest <= self.lookahead, (
                f"taking layer 0 sliced up to layer {watch.furthest} of {n}"
            )
        gen.close()

    def test_output_is_deterministic(self, technology, model, settings):
        a = [fingerprint(x) for x in technology.start(model, settings).plan()]
        b = [fingerprint(x) for x in technology.start(model, settings).plan()]
        assert a == b, (
            "two plans of the same model and settings differ; likely cause: a counter, clock "
            "or random number in the layers"
        )
        again = technology.start(model, settings)
        assert technology.start(model, settings).prologue() == again.prologue(), (
            "two prologues of the same job differ"
        )

    def test_closing_the_plan_stops_it(self, job, watch, settings):
        self._enough_layers(job, settings)
        gen = job.plan()
        next(gen)
        next(gen)
        sliced = set(watch.sections)
        gen.close()
        with pytest.raises(StopIteration):
            next(gen)
        assert watch.sections == sliced, (
            "closing the plan should slice nothing more; it sliced "
            f"{sorted(watch.sections - sliced)}"
        )

    def test_runner_stops_the_planner_on_a_fault(self, technology, model, settings, job, watch):
        self._enough_layers(job, settings)

        class Failing(RecordingSink):
            def write(self, layer):
                super().write(layer)
                if len(self.layers) == 2:
                    raise LiproError("the test sink failed")

        sink = Failing("fault", technology, settings, model)
        run = runner.Run(job, range(job.layer_count), sink)
        with pytest.raises(LiproError, match="the test sink failed"):
            runner.execute(run)
        assert sink.events[-1][0] == "abort", f"expected the sink aborted, got {sink.events[-1]}"
        alive = [t for t in threading.enumerate() if t.name == "lipro-planner" and t.is_alive()]
        assert not alive, "the planner thread still runs after the fault"
        assert watch.layers <= 2 + runner.QUEUE_SIZE + 1, (
            f"expected at most {3 + runner.QUEUE_SIZE} layers planned after a fault at layer 2, "
            f"got {watch.layers}; likely cause: plan() does not stop when its generator is closed"
        )

    def test_everything_is_inside_the_build_volume(self, technology, settings, job):
        volume = np.asarray(technology.build_volume(settings), dtype=float)
        assert volume.shape == (2, 3) and np.all(volume[1] > volume[0]), (
            f"build_volume must be ((x0, y0, z0), (x1, y1, z1)) with x1 > x0 ..., got {volume}"
        )
        lines = job.prologue()
        for layer in job.plan():
            assert volume[0, 2] <= layer.z <= volume[1, 2] + 1e-9, (
                f"layer {layer.index}: z={layer.z:g} is outside the build volume's z "
                f"{volume[0, 2]:g}..{volume[1, 2]:g}"
            )
            for p in layer.paths:
                pts = np.asarray(p.points, dtype=float)
                inside = np.all(pts >= volume[0, :2] - 1e-6) and np.all(pts <= volume[1, :2] + 1e-6)
                assert inside, (
                    f"layer {layer.index}: a {p.kind} path spans x {pts[:, 0].min():g}.."
                    f"{pts[:, 0].max():g}, y {pts[:, 1].min():g}..{pts[:, 1].max():g}; expected "
                    f"inside the build volume x {volume[0, 0]:g}..{volume[1, 0]:g}, y "
                    f"{volume[0, 1]:g}..{volume[1, 1]:g}"
                )
            if layer.image is not None:
                assert layer.image.ndim == 2 and layer.image.dtype == np.uint8, (
                    f"layer {layer.index}: expected a 2-D uint8 image, got "
                    f"{layer.image.ndim}-D {layer.image.dtype}"
                )
            lines += layer.gcode
        lines += job.epilogue()
        lines += technology.abort(settings)
        if lines:
            from lipro_core.printer.guard import Limits

            Limits.from_settings(technology, settings).check_all(lines, technology.name)

    def test_has_the_machine_settings(self, settings):
        from lipro_core.machine import MACHINE

        missing = [name for name in MACHINE if name not in settings]
        assert not missing, f"settings lack the core's machine settings {missing}"

    def test_the_guard_refuses_too_fast_and_too_hot(self, technology, settings):
        """``max_speed`` and the temperature limits are core keys: the printer guard
        refuses a move above the one and a heater command above the others."""
        from lipro_core.printer.guard import Limits

        (x0, y0, _), (x1, y1, _) = np.asarray(technology.build_volume(settings), dtype=float)
        x, y = (x0 + x1) / 2, (y0 + y1) / 2
        feed = float(settings["max_speed"]) * 60
        Limits.from_settings(technology, settings).check(f"G1 X{x:.3f} Y{y:.3f} F{feed:.3f}")
        with pytest.raises(MachineError, match="max_speed"):
            Limits.from_settings(technology, settings).check(f"G1 X{x:.3f} F{feed + 60:.3f}")
        for code, key in (("M104", "max_nozzle_temperature"), ("M140", "max_bed_temperature")):
            limits = Limits.from_settings(technology, settings)
            limits.check(f"{code} S{settings[key]:g}")
            with pytest.raises(MachineError, match=key):
                limits.check(f"{code} S{settings[key] + 1:g}")

    def test_one_slicer_per_run(self, technology, tmp_path, monkeypatch):
        """``lipro run`` slices through the Job's one Slicer (none for a technology that
        does not slice): the layer count, the checks and the plan share it."""
        from lipro_core import cli
        from lipro_core.testing.helpers import count_slicers

        built = count_slicers(monkeypatch)
        part = tmp_path / "cube.stl"
        self.make_model().components[0].mesh.save_stl(part)
        out = tmp_path / ("part" + technology.default_suffix)
        args = ["-q", "run", "--tech", technology.name, str(part), "-o", str(out)]
        if self.profile is not None:
            args += ["--profile", self.profile]
        for item in self.overrides:
            args += ["--set", item]
        status = cli.main(args)
        assert status == 0, f"`lipro {' '.join(args)}` exited {status}, expected 0 (see stderr)"
        assert len(built) <= 1, (
            f"expected at most 1 Slicer for one run, got {len(built)}; likely cause: the "
            "technology slices outside its Job (use job.slicer)"
        )

    # -- errors -----------------------------------------------------------

    def test_clean_errors(self, technology, settings):
        volume = np.asarray(technology.build_volume(settings), dtype=float)
        huge = cube_model(tuple((volume[1] - volume[0]) * 2 + 1), source="huge cube")
        with pytest.raises(ModelError, match="build volume"):
            runner.place(huge, volume, True)
        model = runner.place(self.make_model(), volume, True)
        job = technology.start(model, settings)
        n = job.layer_count
        assert list(job.plan(range(n, n))) == [], "plan() of an empty range must yield nothing"
