"""Helpers of the web tests: a real uvicorn on 127.0.0.1, an HTTP client, virtual printers on
pseudo-terminals, and readers of the commands a virtual printer executed."""

from __future__ import annotations

import json
import shutil
import socket
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import uvicorn
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from lipro_sim.ports import PtyServer
from lipro_web.app import create_app
from lipro_web.config import Printer
from lipro_web.server import Server

from lipro_core.printer.gcode import parse, strip_comment

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: LineSender options for virtual printers: no half-second boot wait per job (the timeouts
#: stay long: a loaded machine may starve the pseudo-terminal thread for seconds).
FAST = dict(timeout=10.0, poll=0.02, boot_quiet=0.05, resend_grace=0.05, connect_timeout=8.0)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Response:
    def __init__(self, status: int, body: bytes, headers: dict):
        self.status, self.body, self.headers = status, body, headers

    @property
    def json(self):
        return json.loads(self.body)


class Client:
    """Requests to ``url`` with the API key (``key=None``: none)."""

    def __init__(self, url: str, key: str | None):
        self.url, self.key = url, key

    def request(self, method: str, path: str, body=None, headers=None, key="default"):
        key = self.key if key == "default" else key
        data = body
        hdrs = dict(headers or {})
        if isinstance(body, (dict, list)):
            data = json.dumps(body).encode()
            hdrs.setdefault("Content-Type", "application/json")
        if key is not None:
            hdrs["X-Api-Key"] = key
        req = urllib.request.Request(self.url + path, data=data, method=method, headers=hdrs)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                return Response(r.status, r.read(), dict(r.headers))
        except urllib.error.HTTPError as e:
            return Response(e.code, e.read(), dict(e.headers))

    def get(self, path, **kw):
        return self.request("GET", path, **kw)

    def post(self, path, body=None, **kw):
        return self.request("POST", path, body if body is not None else b"", **kw)

    def patch(self, path, body, **kw):
        return self.request("PATCH", path, body, **kw)

    def wait(self, job_id: int, states, timeout: float = 30.0) -> dict:
        """Poll the job until its state is one of ``states``."""
        deadline = time.monotonic() + timeout
        while True:
            job = self.get(f"/api/v1/jobs/{job_id}").json
            if job["state"] in states:
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job {job_id} stayed {job['state']}: {job}")
            time.sleep(0.02)


class Live(Client):
    """A Server on a real uvicorn in a thread; ``close()`` stops it (jobs pause first)."""

    def __init__(self, tmp: Path, printers: dict[str, Printer], **options):
        root, data = tmp / "files", tmp / "data"
        root.mkdir(exist_ok=True)
        data.mkdir(exist_ok=True)
        shutil.copy(EXAMPLES / "cube.p3d", root / "cube.p3d")
        self.server = Server(root, data, printers, "test-key-123", **options)
        port = free_port()
        config = uvicorn.Config(
            create_app(self.server),
            host="127.0.0.1",
            port=port,
            log_level="warning",
            ws="websockets-sansio",
        )
        self.uvicorn = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.uvicorn.run, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.uvicorn.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.01)
        super().__init__(f"http://127.0.0.1:{port}", "test-key-123")
        self.root = root

    def close(self) -> None:
        self.uvicorn.should_exit = True
        self.thread.join(20)
        self.server.store.close()


def pty_printer(**faults) -> PtyServer:
    return PtyServer(VirtualMarlin(Faults(banner=False, **faults))).start()


def executed(printer: VirtualMarlin) -> list[str]:
    """The commands the virtual printer executed from numbered lines, without M105 polls."""
    return [c for c in printer.job_log() if c != "M105"]


def wire(lines) -> list[str]:
    """G-code lines as the sender puts them on the wire (comments and blanks gone)."""
    return [t for t in (strip_comment(x) for x in lines) if t]


def extrusion_by_z(lines) -> dict[float, float]:
    """E (relative extrusion) of the moves in X/Y per Z height, walking the moves: a
    retraction and its undoing are left out (they may happen at different heights: a pause
    retracts at its layer, the resume primes at the lifted height)."""
    z, out = 0.0, {}
    for line in lines:
        code, p = parse(line)
        if code not in ("G0", "G1"):
            continue
        if "Z" in p:
            z = round(p["Z"], 3)
        if "E" in p and ("X" in p or "Y" in p):
            out[z] = out.get(z, 0.0) + p["E"]
    return out


def z_heights(lines) -> list[float]:
    """Every Z a move goes to, in order."""
    out = []
    for line in lines:
        code, p = parse(line)
        if code in ("G0", "G1") and "Z" in p:
            out.append(round(p["Z"], 3))
    return out
