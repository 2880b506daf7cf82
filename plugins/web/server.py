"""The print server: its folders, key, printers, database, job manager; ``serve`` runs it."""

from __future__ import annotations

import gc
import signal
import socket
import sys
from pathlib import Path

from lipro_web.config import Printer, default_data, load_key, load_printers, prepare_root
from lipro_web.events import EventBus
from lipro_web.jobs import JobManager
from lipro_web.store import Store

from lipro_core.errors import SettingsError
from lipro_core.runner import GC_THRESHOLDS

#: Default upload limit: 200 MB.
MAX_UPLOAD = 200_000_000


class Server:
    """Everything a route needs, as ``request.app.state.server``.

    ``root`` (the user's files), ``data`` (database, key, logs), ``key``, ``printers``
    (name -> Printer), ``jobs`` (the JobManager), ``store``, ``events`` (the EventBus),
    ``max_upload`` (bytes), ``octoprint_printer`` (the OctoPrint routes' printer) and
    ``selected`` (printer -> the file OctoPrint clients selected).
    """

    def __init__(
        self,
        root: Path,
        data: Path,
        printers: dict[str, Printer],
        key: str,
        max_upload: int = MAX_UPLOAD,
        octoprint_printer: str | None = None,
    ):
        if not printers:
            raise SettingsError("the server needs at least one printer")
        if octoprint_printer is not None and octoprint_printer not in printers:
            raise SettingsError(
                f"--octoprint-printer {octoprint_printer!r}: no such printer; printers: "
                + ", ".join(printers)
            )
        self.root = root
        self.data = data
        self.printers = printers
        self.key = key
        self.max_upload = max_upload
        self.octoprint_printer = octoprint_printer or next(iter(printers))
        self.selected: dict[str, str] = {}
        self.store = Store(data / "lipro.sqlite3")
        self.events = EventBus()
        self.jobs = JobManager(self.store, printers, root, self.events)

    @classmethod
    def from_options(
        cls,
        root: Path | None = None,
        data: Path | None = None,
        printers: Path | None = None,
        new_key: bool = False,
        max_upload: int = MAX_UPLOAD,
        octoprint_printer: str | None = None,
    ) -> Server:
        """A server from ``lipro serve``'s options (folders made, examples copied, key read)."""
        root = Path(root or "lipro-files")
        data = Path(data) if data else default_data()
        prepare_root(root)
        data.mkdir(parents=True, exist_ok=True)
        table = load_printers(printers)
        return cls(root, data, table, load_key(data, new_key), max_upload, octoprint_printer)


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket whose connections send small writes at once (TCP_NODELAY).

    Made with ``IPPROTO_TCP`` so that asyncio sets TCP_NODELAY on each accepted connection
    itself (it does so only for that protocol number); without it an answer's body waited
    for the client's delayed ACK, 40 ms, on every request of a kept-alive connection.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # Linux: accepted ones inherit it
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        raise SettingsError(f"cannot listen on {host}:{port} ({e.strerror})") from None
    sock.listen(128)  # connections wait from now on, before the app has started
    return sock


def serve(server: Server, host: str = "127.0.0.1", port: int = 5000) -> int:
    """Run until Ctrl-C or SIGTERM; running jobs pause at a layer boundary first."""
    import uvicorn
    from lipro_web.app import create_app

    sock = listen(host, port)
    actual = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    if host not in ("127.0.0.1", "localhost", "::1"):
        print(
            f"lipro serve: listening on {host}, not only this computer: anyone who has the API "
            "key can drive the printers",
            file=sys.stderr,
        )
    print(f"LIPRO server on http://{shown}:{actual}/  API key: {server.key}", flush=True)
    print(f"open: http://{shown}:{actual}/?key={server.key}", flush=True)  # the page keeps it
    config = uvicorn.Config(
        create_app(server), log_level="warning", lifespan="on", ws="websockets-sansio"
    )
    # as `lipro run` does while a job runs (lipro_core.runner.fewer_collections): planning and
    # streaming make many short-lived objects and few cycles; for the server's whole life,
    # since jobs on several printers overlap
    gc.set_threshold(*GC_THRESHOLDS)
    for sig in (signal.SIGINT, signal.SIGTERM):
        # uvicorn stops gracefully on these, then raises the signal again for the handler it
        # found: this one, so a stop that was asked for exits with status 0
        signal.signal(sig, lambda signum, frame: None)
    uvicorn.Server(config).run(sockets=[sock])
    server.store.close()
    return 0
