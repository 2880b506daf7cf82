"""Jobs: one queue and one worker thread per printer; create, pause, change, resume, cancel.

A job is validated completely when it is created (``Plan.validate``); nothing reaches a
printer before that. The worker of its printer (lipro_web.worker) takes the queued jobs in
order and runs the layer loop; the API threads ask it to pause, resume or cancel through the
job's ``Run`` and the manager's condition ``cv``. A job's JSON is lipro_web.jobjson's.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from lipro_web.config import Printer
from lipro_web.errors import Conflict, NotFound
from lipro_web.events import EventBus
from lipro_web.jobjson import job_json
from lipro_web.printing import Plan, Request, refuse
from lipro_web.store import Store
from lipro_web.worker import Run, Worker

from lipro_core.errors import LiproError, SettingsError

STATES = ("queued", "running", "pausing", "paused", "done", "failed", "cancelled", "interrupted")
#: States in which a job holds its printer.
ACTIVE = ("running", "pausing", "paused")
#: Seconds a shutdown waits for running jobs to reach a layer boundary and pause.
SHUTDOWN_WAIT = 60.0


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
            t = threading.Thread(target=Worker(self, p).run, name=f"lipro-{p.name}")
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
        return self._public(self._row(job_id))

    def list(self, printer: str | None = None) -> list[dict]:
        if printer is not None:
            self.printer(printer)
        return [self._public(r) for r in self.store.jobs(printer=printer)]

    def _public(self, row: dict) -> dict:
        return job_json(row, self.runs.get(row["id"]), self.store.changes(row["id"]))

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
            **getattr(plan, "file", {}),  # a G-code file's size and mtime (the resume checks)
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
                self.record(job_id, row["printer"], "pausing")
        return self.get(job_id)

    def resume(self, job_id: int) -> dict:
        row = self._row(job_id)
        if row["state"] == "interrupted" and row["file"].lower().endswith(".gcode"):
            plan = self.plan_of(self.printer(row["printer"]), row)  # outside cv: reads the file
            try:
                plan.unchanged_since(row)
                plan.resume_prologue(row["layer"], row["z"])
            except LiproError as e:
                self.plans.pop(job_id, None)  # read again next time: the file may be put back
                raise Conflict(f"job {job_id} cannot resume: {e}") from None
        with self.cv:
            row = self._row(job_id)
            run = self.runs.get(job_id)
            if row["state"] == "paused" and run is not None:
                run.resume = True
                self.cv.notify_all()
            elif row["state"] == "interrupted":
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
                self.record(job_id, row["printer"], "cancelled", finished=time.time())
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
        plan = run.plan if run is not None else self.plan_of(printer, row)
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

    # -- for the workers -------------------------------------------------------------------

    def record(self, job_id: int, printer: str, state: str, **fields: Any) -> None:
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

    def plan_of(self, printer: Printer, row: dict) -> Plan:
        """The job's Plan: the one it was validated or changed to, else validated again."""
        plan = self.plans.get(row["id"])
        if plan is None:
            shift = row.get("shift")
            import numpy as np

            plan = Plan.validate(
                self.request(printer, row), None if shift is None else np.asarray(shift)
            )
            self.plans[row["id"]] = plan
        return plan
