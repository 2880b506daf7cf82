"""A job as the API shows it: its database row with progress, elapsed and remaining time."""

from __future__ import annotations

import time

from lipro_web.worker import Run


def job_json(row: dict, run: Run | None, changes: list) -> dict:
    """The job of ``row`` (its ``run`` if a worker holds it, its recorded ``changes``)."""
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
        "changes": changes,
        "warnings": row["warnings"] or [],
        "error": row["error"],
        "created": row["created"],
        "started": row["started"],
        "finished": row["finished"],
    }
