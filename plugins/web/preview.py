"""The workshop's model cache: a model file at a query (``Query``), loaded once (``Work``), and
the few most recent of them (``Works``), with what has been computed from each: its solid,
its planned layers, its estimate. Every method blocks; the routes call them in a thread."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lipro_web.errors import NotFound
from starlette.requests import Request

from lipro_core.errors import ModelError, SettingsError

CACHE = 6  # models kept loaded (each with its solid and planned layers)
LAYERS = 32  # planned layers kept per model
ANSWERS = 256  # layers' encoded answers kept per model (the page's; about 30 kB each)
AHEAD = 64  # layers planned ahead around the last one the page asked for (lipro_web.ahead)


def setting_text(value: Any) -> str:
    """A setting's value as ``--set`` would write it (``true``, ``1,2``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return ",".join(setting_text(v) for v in value)
    return str(value)


@dataclass(frozen=True)
class Query:
    """What a model is computed for: its parameters and the technology's settings."""

    params: tuple[tuple[str, str], ...] = ()
    tech: str | None = None
    profile: str | None = None
    overrides: tuple[str, ...] = ()

    @classmethod
    def of(cls, request: Request) -> Query:
        q = request.query_params
        params = []
        for item in q.getlist("D"):
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise SettingsError(f"D={item!r}: expected name=value, for example D=blades=6")
            params.append((name.strip(), value.strip()))
        tech, profile, overrides = q.get("tech"), q.get("profile") or None, []
        name = q.get("printer")
        if name:
            printers = request.app.state.server.printers
            if name not in printers:
                raise NotFound(
                    f"printer {name!r} does not exist; printers: {', '.join(printers) or 'none'}"
                )
            printer = printers[name]
            tech, profile = printer.technology, profile or printer.profile
            overrides = [f"{k}={setting_text(v)}" for k, v in (printer.settings or {}).items()]
        overrides += q.getlist("set")
        return cls(tuple(params), tech, profile, tuple(overrides))


@dataclass
class Work:
    """One model file at one query: loaded, placed, and what has been computed from it."""

    path: Path
    query: Query
    model: Any = None
    job: Any = None  # the technology's Job: its one Slicer keeps the Sections it cut
    volume: Any = None
    lock: threading.Lock = field(default_factory=threading.Lock)  # the Job's plans and slices
    solid_lock: threading.Lock = field(default_factory=threading.Lock)
    loading: threading.Lock = field(default_factory=threading.Lock)
    loaded: bool = False
    _solid: Any = None
    _plans: OrderedDict = field(default_factory=OrderedDict)
    _answers: OrderedDict = field(default_factory=OrderedDict)
    _answers_lock: threading.Lock = field(default_factory=threading.Lock)
    _estimate: dict | None = None

    @property
    def technology(self):
        return None if self.job is None else self.job.technology

    @property
    def settings(self):
        return None if self.job is None else self.job.settings

    @property
    def layer_count(self) -> int:
        return 0 if self.job is None else self.job.layer_count

    def load(self, label: str, reuse: bool = False) -> None:
        """Run the script (``reuse``: in its kept child, as a mask change does) and place it."""
        from lipro_core import model as model_mod
        from lipro_core import plugins, profiles, runner, solid
        from lipro_core.placement import place

        params = dict(self.query.params)
        try:
            if self.query.tech:
                technology = plugins.technology(self.query.tech)
                settings = profiles.resolve(technology, self.query.profile, self.query.overrides)
                loaded = model_mod.load(self.path, params, reuse=reuse)
                runner.check_components(loaded, settings)
                self.volume = np.asarray(technology.build_volume(settings), float)
                self.model = place(loaded, self.volume, bool(settings.get("center", True)))
                self.job = technology.start(self.model, settings)
            else:
                self.model = solid.centred(model_mod.load(self.path, params, reuse=reuse))
        except ModelError as exc:
            raise type(exc)(str(exc).replace(str(self.path), label)) from None

    def solid(self):
        from lipro_core import solid

        with self.solid_lock:
            if self._solid is None:
                self._solid = solid.solid(self.model)
            return self._solid

    def layer(self, k: int):
        """Layer ``k`` planned alone by the technology (kept for the next requests)."""
        self._check(k)
        with self.lock:
            if k in self._plans:
                self._plans.move_to_end(k)
                return self._plans[k]
            layer = self.job.layer(k)
            self._plans[k] = layer
            while len(self._plans) > LAYERS:
                self._plans.popitem(last=False)
            return layer

    def answer(self, key: Hashable, make: Callable[[], bytes]) -> bytes:
        """The answer kept under ``key`` (a layer's encoding), made by ``make`` the first time."""
        with self._answers_lock:
            found = self._answers.get(key)
            if found is not None:
                self._answers.move_to_end(key)
                return found
        data = make()  # outside the lock: it plans (under self.lock)
        with self._answers_lock:
            self._answers[key] = data
            while len(self._answers) > ANSWERS:
                self._answers.popitem(last=False)
        return data

    def answered(self, key: Hashable) -> bool:
        with self._answers_lock:
            return key in self._answers

    def top(self, k: int) -> float:
        return float(self.job.slicer.top(k))

    def section(self, k: int, layer):
        """The Section layer ``k`` was planned from (the plan's own, else sliced)."""
        found = layer.info.get("section")
        return found if found is not None else self.section_only(k)

    def section_only(self, k: int):
        """Layer ``k``'s Section, sliced without planning the layer."""
        self._check(k)
        with self.lock:
            return self.job.slicer.section(k)

    def _check(self, k: int) -> None:
        if self.technology is None:
            raise SettingsError("a layer preview needs a printer (printer=NAME) or tech=TECH")
        if not 0 <= k < self.layer_count:
            raise NotFound(
                f"layer {k}: the model has {self.layer_count} layers (0 to {self.layer_count - 1})"
            )

    def estimate(self) -> dict:
        from lipro_core.technology import Totals

        if self._estimate is None:
            totals = Totals()
            whole = self.technology.start(self.model, self.settings)  # its own Slicer
            for layer in whole.plan(range(self.layer_count)):
                totals.add(layer)
            self._estimate = {
                "layers": self.layer_count,
                **self.technology.summary(totals, self.settings),
            }
        return self._estimate


class Works:
    """The few most recent Works, by (file, modification time, query)."""

    def __init__(self, size: int = CACHE):
        self.size = size
        self._items: OrderedDict[tuple, Work] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, path: Path, query: Query, label: str) -> Work:
        """The Work for this file and query, loaded once: a request that comes while another
        loads the same one waits for it instead of running the script a second time."""
        key = (str(path), path.stat().st_mtime_ns, query)
        with self._lock:
            work = self._items.get(key)
            if work is None:
                work = self._items[key] = Work(path, query)
                while len(self._items) > self.size:
                    self._items.popitem(last=False)
            else:
                self._items.move_to_end(key)
        with work.loading:
            if not work.loaded:
                try:
                    work.load(label, reuse=True)  # the next change of this file: its kept child
                except BaseException:
                    with self._lock:
                        if self._items.get(key) is work:
                            del self._items[key]
                    raise
                work.loaded = True
        return work
