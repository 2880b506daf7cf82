"""Jobs: one queue and one worker thread per printer, the layer loop, pause / change / resume.

A job is validated completely when it is created (``Plan.validate``); nothing reaches a
printer before that. The worker of its printer takes the queued jobs in order and runs the
layer loop: before each layer it looks for a pause request, after each layer it records the
layer in the database (so a killed server finds the job ``interrupted`` there) and publishes
the progress. A pause keeps the connection open; a change while paused swaps the plan, and
the loop plans again from the next layer with the new values.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lipro_web.config import Printer
from lipro_web.errors import Conflict, NotFound
from lipro_web.events import EventBus
from lipro_web.machine import Machine, machine_for
from lipro_web.printing import Plan, Request, refuse
from lipro_web.store import Store

from lipro_core.errors import Cancelled, LiproError, SettingsError

log = logging.getLogger("lipro.web")

STATES = ("queued", "running", "pausing", "paused", "done", "failed", "cancelled", "interrupted")
#: States in which a job holds its printer.
ACTIVE = ("running", "pausing", "paused")
#: Seconds a shutdown waits for running jobs to reach a layer boundary and pause.
SHUTDOWN_WAIT = 60.0


class ShutDown(Exception):
    """The server stops: the job stays paused and is found interrupted at the next start."""


@dataclass
class Run:
    """A job in the hands of its printer's worker: what the API threads may ask of it."""

    job_id: int
    plan: Plan
    machine: Machine | None = None
    pause: bool = False
    pause_at: int | None = None
    resume: bool = False
    cancel: bool = False
    halted: bool = False
    running_since: float | None = None
    elapsed: float = 0.0
    temperatures: dict = field(default_factory=dict)


class JobManager:
    """Creates, queues, runs and controls the jobs of every printer."""

    def __init__(self, store: Store, printers: dict[str, Printer], root: Path, events: EventBus):
        self.store = store
        self.printers = printers
        self.root = root
        self.events = events
        self.cv = threading.Condition()
        self.runs: dict[int, Run] = {}
        self.plans: dict[int, Plan] = {}
        self.halted: set[str] = set()
        self.temperatures: dict[str, dict] = {}
        self.closing = False
        self.threads: list[threading.Thread] = []

    # -- life cycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Mark the jobs a previous server left in hand as interrupted; start the workers."""
        for row in self.store.jobs(states=ACTIVE):
            self.store.update_job(row["id"], state="interrupted")
            self.store.note(row["id"], row["printer"], "interrupted", row["layer"])
        for p in self.printers.values():
            self.store.save_printer(p.name, p.technology, p.profile, p.port, p.settings)
            t = threading.Thread(target=self._worker, args=(p,), name=f"lipro-{p.name}")
            t.daemon = True
            t.start()
            self.threads.append(t)

    def shutdown(self, wait: float = SHUTDOWN_WAIT) -> None:
        """Pause the running jobs at their next layer boundary, then stop the workers."""
        with self.cv:
            self.closing = True
            for run in self.runs.values():
                run.pause = True
            self.cv.notify_all()
        deadline = time.monotonic() + wait
        for t in self.threads:
            t.join(max(0.0, deadline - time.monotonic()))

    # -- queries -----------------------------------------------------------------------------

    def printer(self, name: str) -> Printer:
        if name not in self.printers:
            raise NotFound(
                f"no printer {name!r}; printers: {', '.join(self.printers) or 'none configured'}"
            )
        return self.printers[name]

    def printer_info(self, name: str) -> dict:
        p = self.printer(name)
        queued = self.store.jobs(printer=name, states=("queued",))
        active = self.store.jobs(printer=name, states=ACTIVE)
        job = active[0] if active else None
        if name in self.halted:
            state = "halted"
        elif job is None:
            state = "idle"
        else:
            state = "paused" if job["state"] == "paused" else "printing"
        return {
            "name": p.name,
            "technology": p.technology,
            "profile": p.profile,
            "port": p.port,
            "state": state,
            "job": job["id"] if job else None,
            "queue": [j["id"] for j in sorted(queued, key=lambda j: j["queue_order"])],
            "temperatures": self.temperatures.get(name, {}),
        }

    def get(self, job_id: int) -> dict:
        row = self.store.job(job_id)
        if row is None:
            raise NotFound(f"no job {job_id}")
        return self._public(row)

    def list(self, printer: str | None = None) -> list[dict]:
        if printer is not None:
            self.printer(printer)
        return [self._public(r) for r in self.store.jobs(printer=printer)]

    def _public(self, row: dict) -> dict:
        run = self.runs.get(row["id"])
        first, stop = row["first"], row["stop"]
        layer = row["layer"] if row["layer"] is not None else first
        total = max(1, (stop or 0) - (first or 0))
        done = stop - first if row["state"] == "done" else max(0, layer - first)
        elapsed = row["elapsed"] or 0.0
        if run is not None and run.running_since is not None:
            elapsed = run.elapsed + time.monotonic() - run.running_since
        remaining = None
        if done and row["state"] in ("running", "pausing", "paused"):
            remaining = round(elapsed / done * (total - done), 1)
        return {
            "id": row["id"],
            "file": row["file"],
            "printer": row["printer"],
            "technology": row["technology"],
            "state": row["state"],
            "layer": layer,
            "layers": [first, stop],
            "layer_count": row["layer_count"],
            "progress": round(100.0 * done / total, 1),
            "elapsed_s": round(elapsed, 1),
            "remaining_s": remaining,
            "temperatures": run.temperatures if run else {},
            "params": row["params"] or {},
            "settings": row["settings"] or {},
            "pause_at": row["pause_at"],
            "changes": self.store.changes(row["id"]),
            "warnings": row["warnings"] or [],
            "error": row["error"],
            "created": row["created"],
            "started": row["started"],
            "finished": row["finished"],
        }

    # -- creating ------------------------------------------------------------------------------

    def request(self, printer: Printer, row: dict) -> Request:
        return Request(
            path=self.root / row["file"],
            technology=printer.technology,
            profile=printer.profile,
            machine=printer.settings,
            settings=row.get("settings") or {},
            params=row.get("params") or {},
            layers=row.get("layers"),
        )

    def create(
        self,
        file: str,
        printer: str,
        params: dict | None = None,
        settings: dict | None = None,
        layers: str | None = None,
        pause_at: int | None = None,
    ) -> dict:
        """Validate the whole job (blocking: the script runs in the sandbox), then queue it."""
        p = self.printer(printer)
        row = {"file": file, "params": params or {}, "settings": settings or {}, "layers": layers}
        refuse(row["settings"])
        plan = Plan.validate(self.request(p, row))
        if pause_at is not None and pause_at not in plan.layers:
            raise SettingsError(
                f"pause_at {pause_at}: the job makes layers {plan.layers.start} to "
                f"{plan.layers.stop - 1}"
            )
        now = time.time()
        job_id = self.store.add_job(
            printer=printer,
            file=file,
            technology=plan.technology.name,
            state="queued",
            queue_order=now,
            params=row["params"],
            settings=row["settings"],
            layers=layers,
            first=plan.layers.start,
            stop=plan.layers.stop,
            layer_count=plan.layer_count,
            layer=plan.layers.start,
            pause_at=pause_at,
            warnings=[],
            shift=list(map(float, plan.shift)),
            created=now,
        )
        self.store.note(job_id, printer, "queued", None)
        with self.cv:  # published before the worker can take it
            self.plans[job_id] = plan
            self._job_event(job_id)
            self.cv.notify_all()
        return self.get(job_id)

    # -- control -------------------------------------------------------------------------------

    def _row(self, job_id: int) -> dict:
        row = self.store.job(job_id)
        if row is None:
            raise NotFound(f"no job {job_id}")
        return row

    def pause(self, job_id: int, at: int | None = None) -> dict:
        with self.cv:
            row = self._row(job_id)
            run = self.runs.get(job_id)
            if at is not None:
                if not row["first"] <= at < row["stop"]:
                    raise SettingsError(
                        f"pause at {at}: job {job_id} makes layers {row['first']} to "
                        f"{row['stop'] - 1}"
                    )
                self.store.update_job(job_id, pause_at=at)
                if run is not None:
                    run.pause_at = at
            elif row["state"] != "running" or run is None:
                raise Conflict(f"job {job_id} is {row['state']}; only a running job can pause")
            else:
                run.pause = True
                self._set(job_id, row["printer"], "pausing")
        return self.get(job_id)

    def resume(self, job_id: int) -> dict:
        with self.cv:
            row = self._row(job_id)
            run = self.runs.get(job_id)
            if row["state"] == "paused" and run is not None:
                run.resume = True
                self.cv.notify_all()
            elif row["state"] == "interrupted":
                if row["file"].lower().endswith(".gcode"):
                    raise Conflict(
                        f"job {job_id} prints the G-code file {row['file']} as it is, which "
                        "cannot restart in the middle; slice it again from layer "
                        f"{row['layer']} (or start a new job)"
                    )
                self.store.update_job(job_id, state="queued", queue_order=0.0, error=None)
                self.store.note(job_id, row["printer"], "queued", row["layer"], "resume")
                self._job_event(job_id)
                self.cv.notify_all()
            else:
                raise Conflict(
                    f"job {job_id} is {row['state']}; only a paused or interrupted job can resume"
                )
        return self.get(job_id)

    def cancel(self, job_id: int) -> dict:
        with self.cv:
            row = self._row(job_id)
            run = self.runs.get(job_id)
            if run is not None:
                run.cancel = True
                if run.machine is not None:
                    run.machine.stopping.set()
                self.cv.notify_all()
            elif row["state"] in ("queued", "interrupted"):
                self._set(job_id, row["printer"], "cancelled", finished=time.time())
            else:
                raise Conflict(f"job {job_id} is {row['state']}; it cannot be cancelled")
        if run is not None:
            self._wait_for(job_id, ("cancelled", "failed", "done"), 15.0)
        return self.get(job_id)

    def _wait_for(self, job_id: int, states: tuple[str, ...], timeout: float) -> None:
        deadline = time.monotonic() + timeout
        with self.cv:
            while self._row(job_id)["state"] not in states and time.monotonic() < deadline:
                self.cv.wait(0.05)

    def move(self, job_id: int, before: int | None) -> dict:
        """Put a queued job before another queued job of its printer (None: at the end)."""
        with self.cv:
            row = self._row(job_id)
            if row["state"] != "queued":
                raise Conflict(f"job {job_id} is {row['state']}; only a queued job can move")
            if before is None:
                order = time.time()
            else:
                other = self._row(before)
                if other["state"] != "queued" or other["printer"] != row["printer"]:
                    raise Conflict(
                        f"job {before} is not queued on {row['printer']}; a job moves only "
                        "within its printer's queue"
                    )
                earlier = [
                    j["queue_order"]
                    for j in self.store.jobs(printer=row["printer"], states=("queued",))
                    if j["queue_order"] < other["queue_order"] and j["id"] != job_id
                ]
                low = max(earlier) if earlier else other["queue_order"] - 1.0
                order = (low + other["queue_order"]) / 2
            self.store.update_job(job_id, queue_order=order)
        self._printer_event(row["printer"])
        return self.get(job_id)

    def change(self, job_id: int, settings: dict, params: dict) -> dict:
        """While paused or interrupted: the job continues from its layer with these values."""
        refuse(settings)
        row = self._row(job_id)
        if row["state"] not in ("paused", "interrupted"):
            raise Conflict(
                f"job {job_id} is {row['state']}; settings and params change only while paused"
            )
        printer = self.printer(row["printer"])
        run = self.runs.get(job_id)
        plan = run.plan if run is not None else self._plan(printer, row)
        new, warnings = plan.changed(settings, params, row["layer"])  # blocking: the sandbox
        with self.cv:
            row = self._row(job_id)
            if row["state"] not in ("paused", "interrupted"):
                raise Conflict(f"job {job_id} is {row['state']} now; the change was not made")
            self.store.add_change(job_id, row["layer"], params, settings, warnings)
            self.store.update_job(
                job_id,
                settings={**row["settings"], **settings},
                params={**row["params"], **params},
                warnings=(row["warnings"] or []) + warnings,
                layers=new.request.layers,
                stop=new.layers.stop,
                layer_count=new.layer_count,
            )
            self.store.note(job_id, row["printer"], row["state"], row["layer"], "changed")
            if run is not None:
                run.plan = new
            self.plans[job_id] = new
        for w in warnings:
            self.events.publish(
                {"event": "warning", "job": job_id, "printer": row["printer"], "message": w}
            )
        self._job_event(job_id)
        return self.get(job_id)

    def emergency_stop(self, name: str) -> dict:
        """M112 now; the printer's job fails."""
        printer = self.printer(name)
        with self.cv:
            run = next(
                (r for r in self.runs.values() if self._row(r.job_id)["printer"] == name), None
            )
            self.halted.add(name)
            if run is not None:
                run.cancel = run.halted = True
                self.cv.notify_all()
        if run is not None and run.machine is not None:
            run.machine.emergency_stop()
        else:
            from lipro_core.printer.port import emergency_stop

            emergency_stop(printer.port, printer.settings)
        self._printer_event(name)
        return {"printer": name, "sent": "M112"}

    # -- the worker ------------------------------------------------------------------------------

    def _set(self, job_id: int, printer: str, state: str, **fields: Any) -> None:
        """Record a state change (and fields) and publish it."""
        with self.cv:
            self.store.update_job(job_id, state=state, **fields)
            row = self.store.job(job_id)
            self.store.note(job_id, printer, state, row["layer"], fields.get("error") or "")
            self.cv.notify_all()
        self._job_event(job_id)
        self._printer_event(printer)

    def _job_event(self, job_id: int) -> None:
        self.events.publish({"event": "job", "job": self.get(job_id)})

    def _printer_event(self, name: str) -> None:
        self.events.publish({"event": "printer", "printer": self.printer_info(name)})

    def _plan(self, printer: Printer, row: dict) -> Plan:
        plan = self.plans.get(row["id"])
        if plan is None:
            shift = row.get("shift")
            import numpy as np

            plan = Plan.validate(
                self.request(printer, row), None if shift is None else np.asarray(shift)
            )
            self.plans[row["id"]] = plan
        return plan

    def _next(self, printer: Printer) -> dict | None:
        with self.cv:
            while not self.closing:
                queued = self.store.jobs(printer=printer.name, states=("queued",))
                if queued:
                    row = min(queued, key=lambda j: (j["queue_order"], j["id"]))
                    self.runs[row["id"]] = Run(row["id"], None, pause_at=row["pause_at"])
                    return row
                self.cv.wait(1.0)
        return None

    def _worker(self, printer: Printer) -> None:
        while True:
            row = self._next(printer)
            if row is None:
                return
            try:
                self._run(printer, row)
            except Exception:  # a bug must not kill the printer's worker
                log.exception("job %s", row["id"])
                self._set(row["id"], printer.name, "failed", error="internal error")
            finally:
                with self.cv:
                    self.runs.pop(row["id"], None)
                    self.plans.pop(row["id"], None)
                    self.cv.notify_all()

    def _run(self, printer: Printer, row: dict) -> None:
        job_id = row["id"]
        run = self.runs[job_id]
        machine = None
        resumed = row["started"] is not None  # an interrupted job restarting
        try:
            run.plan = self._plan(printer, row)
            machine = run.machine = machine_for(printer.port, run.plan, resumed)
            self.halted.discard(printer.name)
            start = row["layer"] if resumed else run.plan.layers.start
            run.running_since = time.monotonic()
            run.elapsed = row["elapsed"] or 0.0
            self._set(job_id, printer.name, "running", started=row["started"] or time.time())
            if resumed:
                machine.open(run.plan.resume_prologue(start, row["z"]))
            else:
                machine.open(run.plan.prologue())
            self._loop(printer, run, start)
            machine.finish(run.plan.epilogue())
            self._stopped(run, printer, "done")
        except ShutDown:
            self._stopped(run, printer, "paused")
        except Cancelled:
            if run.halted:
                self._stopped(run, printer, "failed", "stopped by an emergency stop (M112)")
            else:
                if machine is not None:
                    machine.safe_end(run.plan.abort())
                self._stopped(run, printer, "cancelled")
        except Exception as e:  # a LiproError, or the port closed under a send by M112
            if not (run.halted or isinstance(e, LiproError)):
                raise
            if machine is not None and not run.halted:
                machine.safe_end(run.plan.abort() if run.plan else [])
            message = "stopped by an emergency stop (M112)" if run.halted else str(e)
            self._stopped(run, printer, "failed", message)
            self.events.publish(
                {"event": "error", "job": job_id, "printer": printer.name, "message": message}
            )
        finally:
            if machine is not None:
                machine.close()

    def _stopped(self, run: Run, printer: Printer, state: str, error: str | None = None) -> None:
        if run.running_since is not None:
            run.elapsed += time.monotonic() - run.running_since
            run.running_since = None
        fields: dict[str, Any] = {"elapsed": run.elapsed, "error": error}
        if state != "paused":
            fields["finished"] = time.time()
        self._set(run.job_id, printer.name, state, **fields)

    def _loop(self, printer: Printer, run: Run, k: int) -> None:
        """Make layers from ``k`` to the end, pausing where asked."""
        while True:
            plan, machine = run.plan, run.machine
            for layer in plan.layers_from(k):
                if run.cancel:
                    raise Cancelled("cancelled")
                if run.pause or run.pause_at == layer.index:
                    break
                self.store.update_job(run.job_id, layer=layer.index, z=plan.layer_top(layer.index))
                machine.write(layer)
                k = layer.index + 1
                self._layer_done(run, printer, k)
            if k >= plan.layers.stop:
                return
            self._pause(run, printer, k)

    def _layer_done(self, run: Run, printer: Printer, k: int) -> None:
        self.store.update_job(run.job_id, layer=k)
        first, stop = run.plan.layers.start, run.plan.layers.stop
        total = max(1, stop - first)
        self.events.publish(
            {
                "event": "layer",
                "job": run.job_id,
                "printer": printer.name,
                "layer": k,
                "progress": round(100.0 * (k - first) / total, 1),
            }
        )
        temps = run.machine.temperatures
        if temps and temps != run.temperatures:
            run.temperatures = self.temperatures[printer.name] = temps
            self.events.publish(
                {"event": "temperatures", "printer": printer.name, "temperatures": temps}
            )

    def _pause(self, run: Run, printer: Printer, k: int) -> None:
        """Park the machine before layer ``k`` and wait for resume, cancel or shutdown."""
        z = run.machine.pause()
        if run.running_since is not None:
            run.elapsed += time.monotonic() - run.running_since
            run.running_since = None
        clear = {"pause_at": None} if run.pause_at == k else {}
        run.pause, run.resume = False, False
        if run.pause_at == k:
            run.pause_at = None
        self._set(run.job_id, printer.name, "paused", layer=k, z=z, elapsed=run.elapsed, **clear)
        with self.cv:
            while not (run.resume or run.cancel or self.closing):
                self.cv.wait(1.0)
        if run.cancel:
            raise Cancelled("cancelled")
        if self.closing and not run.resume:
            run.machine.safe_end(["M104 S0", "M140 S0"])  # nobody watches the heaters now
            raise ShutDown()
        run.machine.plan = run.plan  # the changed plan, if any: its temperatures
        run.machine.resume()
        run.running_since = time.monotonic()
        self._set(run.job_id, printer.name, "running")
