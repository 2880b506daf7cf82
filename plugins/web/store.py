"""The server's database (the standard library's sqlite3): printers, jobs, changes, history.

Every state change and every layer a job finishes is written at once (WAL journal), so a
server killed at any moment finds its jobs where they stood.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS printers (
    name TEXT PRIMARY KEY, technology TEXT, profile TEXT, port TEXT, settings TEXT, seen REAL);
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT, printer TEXT NOT NULL, file TEXT NOT NULL,
    technology TEXT, state TEXT NOT NULL, queue_order REAL, params TEXT, settings TEXT,
    layers TEXT, first INTEGER, stop INTEGER, layer_count INTEGER, layer INTEGER, z REAL,
    pause_at INTEGER, shift TEXT, error TEXT, warnings TEXT, created REAL, started REAL,
    finished REAL, elapsed REAL DEFAULT 0, file_size INTEGER, file_mtime_ns INTEGER);
CREATE TABLE IF NOT EXISTS changes (
    id INTEGER PRIMARY KEY AUTOINCREMENT, job INTEGER NOT NULL, layer INTEGER,
    params TEXT, settings TEXT, warnings TEXT, at REAL);
CREATE TABLE IF NOT EXISTS history (
    id INTEGER PRIMARY KEY AUTOINCREMENT, job INTEGER, printer TEXT, at REAL,
    state TEXT, layer INTEGER, message TEXT);
"""

_JSON = ("params", "settings", "warnings", "shift")

#: Columns added to a table after its first release: (table, column, type). A database made
#: before them gets them at open (NULL in its rows: a G-code job's file was not recorded).
ADDED = (("jobs", "file_size", "INTEGER"), ("jobs", "file_mtime_ns", "INTEGER"))


class Store:
    """One connection shared by the server's threads (a lock around every statement)."""

    def __init__(self, path: Path):
        self.path = path
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._lock = threading.Lock()
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(SCHEMA)
            migrate(self._db)

    def _run(self, sql: str, args: tuple = ()) -> sqlite3.Cursor:
        with self._lock:
            return self._db.execute(sql, args)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # -- printers ----------------------------------------------------------------------------

    def save_printer(self, name: str, technology: str, profile: str | None, port: str,
                     settings: dict) -> None:  # fmt: skip
        self._run(
            "INSERT OR REPLACE INTO printers VALUES (?, ?, ?, ?, ?, ?)",
            (name, technology, profile, port, json.dumps(settings), time.time()),
        )

    # -- jobs --------------------------------------------------------------------------------

    def add_job(self, **fields: Any) -> int:
        fields = {k: json.dumps(v) if k in _JSON else v for k, v in fields.items()}
        names = ", ".join(fields)
        marks = ", ".join("?" for _ in fields)
        cur = self._run(f"INSERT INTO jobs ({names}) VALUES ({marks})", tuple(fields.values()))
        return int(cur.lastrowid)

    def update_job(self, job_id: int, **fields: Any) -> None:
        fields = {k: json.dumps(v) if k in _JSON else v for k, v in fields.items()}
        sets = ", ".join(f"{k} = ?" for k in fields)
        self._run(f"UPDATE jobs SET {sets} WHERE id = ?", (*fields.values(), job_id))

    def job(self, job_id: int) -> dict | None:
        row = self._run("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _decoded(row)

    def jobs(self, printer: str | None = None, states: tuple[str, ...] = ()) -> list[dict]:
        sql, args = "SELECT * FROM jobs", []
        where = []
        if printer is not None:
            where.append("printer = ?")
            args.append(printer)
        if states:
            where.append(f"state IN ({', '.join('?' for _ in states)})")
            args.extend(states)
        if where:
            sql += " WHERE " + " AND ".join(where)
        return [_decoded(r) for r in self._run(sql + " ORDER BY id DESC", tuple(args))]

    # -- changes and history -----------------------------------------------------------------

    def add_change(self, job_id: int, layer: int, params: dict, settings: dict,
                   warnings: list[str]) -> None:  # fmt: skip
        self._run(
            "INSERT INTO changes (job, layer, params, settings, warnings, at) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (job_id, layer, json.dumps(params), json.dumps(settings), json.dumps(warnings),
             time.time()),
        )  # fmt: skip

    def changes(self, job_id: int) -> list[dict]:
        rows = self._run("SELECT * FROM changes WHERE job = ? ORDER BY id", (job_id,))
        return [
            {
                "layer": r["layer"],
                "params": json.loads(r["params"]),
                "settings": json.loads(r["settings"]),
                "warnings": json.loads(r["warnings"]),
            }
            for r in rows
        ]

    def note(self, job_id: int | None, printer: str, state: str, layer: int | None,
             message: str = "") -> None:  # fmt: skip
        self._run(
            "INSERT INTO history (job, printer, at, state, layer, message) VALUES (?,?,?,?,?,?)",
            (job_id, printer, time.time(), state, layer, message),
        )

    def history(self, job_id: int) -> list[dict]:
        rows = self._run("SELECT * FROM history WHERE job = ? ORDER BY id", (job_id,))
        return [dict(r) for r in rows]


def migrate(db: sqlite3.Connection) -> None:
    """Add the ``ADDED`` columns that a database made by an older server lacks."""
    for table, column, kind in ADDED:
        have = {r[1] for r in db.execute(f"PRAGMA table_info({table})")}
        if column not in have:
            db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")


def _decoded(row: sqlite3.Row) -> dict:
    out = dict(row)
    for k in _JSON:
        if out.get(k) is not None:
            out[k] = json.loads(out[k])
    return out
