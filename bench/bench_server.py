"""``lipro serve``: idle memory, event latency, and streaming throughput against ``lipro run``.

- idle PSS: ``lipro serve`` with its two default virtual printers, after start-up and one
  request, from /proc/PID/smaps_rollup (median of ``RUNS`` starts; aim <= 60 MB);
- event latency: a job on a virtual printer on a pseudo-terminal, every WebSocket event's
  arrival minus the time the server stamped on it when it happened (median, 95th percentile,
  max over all events of the runs; aim: each within 100 ms);
- streaming throughput: the same job (examples/cube.p3d, layers 0:LAYERS) through the server
  and through ``lipro run --port``, on the same kind of pseudo-terminal printer: lines per
  second between the first and the last line the printer read (median of ``RUNS`` rounds,
  the two alternating; aim: the server within 5 % of the CLI).

Run: ``.venv/bin/python bench/bench_server.py`` (``RUNS=5 LAYERS=40`` by default).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from lipro_sim.marlin import Faults, PtyServer, VirtualMarlin
from websockets.sync.client import connect

RUNS = int(os.environ.get("RUNS", "5"))
LAYERS = int(os.environ.get("LAYERS", "40"))
HERE = Path(__file__).resolve().parent
CUBE = HERE.parent / "examples" / "cube.p3d"
LIPRO = str(Path(sys.executable).parent / "lipro")


class TimedMarlin(VirtualMarlin):
    """A virtual printer that notes when it reads its first and its last numbered line."""

    def __init__(self):
        super().__init__(Faults(banner=False))
        self.first = self.last = None

    def _numbered(self, line, star):
        now = time.perf_counter()
        if not line.upper().startswith(("N0 M110", "N0 M110 N0")):
            self.first = self.first or now
            self.last = now
        super()._numbered(line, star)

    def lines_per_s(self) -> tuple[float, int]:
        n = len([c for c in self.job_log() if c != "M105"])  # the server's temperature polls
        return n / (self.last - self.first), n


class Serve:
    """``lipro serve`` in a child process."""

    def __init__(self, tmp: Path, printers: Path | None = None):
        cmd = [LIPRO, "serve", "--port", "0", "--root", str(tmp / "files"), "--data",
               str(tmp / "data")]  # fmt: skip
        if printers is not None:
            cmd += ["--printers", str(printers)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        words = self.proc.stdout.readline().split()
        self.url, self.key = words[3].rstrip("/"), words[6]

    def call(self, method: str, path: str, body: dict | None = None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(
            self.url + path, data=data, method=method, headers={"X-Api-Key": self.key}
        )
        with urllib.request.urlopen(req, timeout=60) as r:
            return json.loads(r.read() or b"null")

    def wait(self, job_id: int) -> dict:
        while (job := self.call("GET", f"/api/v1/jobs/{job_id}"))["state"] not in (
            "done",
            "failed",
        ):
            time.sleep(0.25)
        return job

    def pss_kb(self) -> int:
        text = Path(f"/proc/{self.proc.pid}/smaps_rollup").read_text()
        return next(int(ln.split()[1]) for ln in text.splitlines() if ln.startswith("Pss:"))

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(30)


def printers_file(tmp: Path, path: str) -> Path:
    f = tmp / "printers.toml"
    f.write_text(f'[printers.p]\ntechnology = "fff"\nprofile = "generic-marlin"\nport = "{path}"\n')
    return f


def idle_pss() -> float:
    values = []
    for _ in range(RUNS):
        with tempfile.TemporaryDirectory() as tmp:
            s = Serve(Path(tmp))
            s.call("GET", "/api/v1/printers")
            time.sleep(1.0)
            values.append(s.pss_kb() / 1024)
            s.stop()
    return statistics.median(values)


def server_run(tmp: Path, latencies: list[float] | None = None) -> tuple[float, int]:
    printer = TimedMarlin()
    pty = PtyServer(printer).start()
    (tmp / "files").mkdir(exist_ok=True)
    (tmp / "files" / "cube.p3d").write_bytes(CUBE.read_bytes())
    s = Serve(tmp, printers_file(tmp, pty.path))
    body = {"file": "cube.p3d", "printer": "p", "layers": f"0:{LAYERS}"}
    try:
        if latencies is None:  # throughput: nothing else in this process but the printer
            assert s.wait(s.call("POST", "/api/v1/jobs", body)["id"])["state"] == "done"
        else:
            with connect(f"{s.url.replace('http', 'ws')}/api/v1/events?key={s.key}") as ws:
                ws.recv(timeout=10)  # hello
                s.call("POST", "/api/v1/jobs", body)
                while True:
                    m = json.loads(ws.recv(timeout=60))
                    latencies.append(time.time() - m["time"])
                    if m["event"] == "job" and m["job"]["state"] in ("done", "failed"):
                        break
    finally:
        s.stop()
        pty.stop()
    return printer.lines_per_s()


def cli_run() -> tuple[float, int]:
    printer = TimedMarlin()
    pty = PtyServer(printer).start()
    try:
        subprocess.run(
            [LIPRO, "run", "--tech", "fff", str(CUBE), "--port", pty.path, "--layers",
             f"0:{LAYERS}", "-q"],
            check=True,
        )  # fmt: skip
    finally:
        pty.stop()
    return printer.lines_per_s()


def main() -> None:
    print(f"idle PSS of lipro serve: {idle_pss():.1f} MB (median of {RUNS}; aim <= 60 MB)")
    latencies: list[float] = []
    server, cli, lines = [], [], set()
    for _ in range(RUNS):
        with tempfile.TemporaryDirectory() as tmp:
            server_run(Path(tmp), latencies)
        with tempfile.TemporaryDirectory() as tmp:
            rate, n = server_run(Path(tmp))
        server.append(rate)
        lines.add(n)
        rate, n = cli_run()
        cli.append(rate)
        lines.add(n)
    lat = sorted(latencies)
    p95 = lat[int(0.95 * (len(lat) - 1))]
    print(
        f"event latency: median {statistics.median(lat) * 1e3:.1f} ms, 95 % {p95 * 1e3:.1f} ms, "
        f"max {lat[-1] * 1e3:.1f} ms over {len(lat)} events (aim: each within 100 ms)"
    )
    s, c = statistics.median(server), statistics.median(cli)
    print(
        f"streaming {sorted(lines)} lines, cube layers 0:{LAYERS}: server {s:.0f} lines/s, "
        f"lipro run {c:.0f} lines/s, server/CLI {s / c:.3f} (median of {RUNS}; aim >= 0.95)"
    )


if __name__ == "__main__":
    main()
