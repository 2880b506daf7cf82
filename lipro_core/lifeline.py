"""Child processes that end with the ``lipro`` process that started them.

A P3D script's sandbox child and an FFF planning worker run in process groups of their
own (so a Ctrl-C reaches only the parent, which decides). When the parent is killed
outright (SIGKILL, an OOM killer) they would run on forever with parent 1, so each
child calls ``die_with_parent``: on Linux the kernel sends it SIGKILL when the parent
goes (``PR_SET_PDEATHSIG``); elsewhere a daemon thread watches the parent. A CPU-time
limit (``limit_cpu``) is the backstop for a child that escapes both. In the parent,
``termination_stops`` makes SIGTERM and SIGHUP (a ``timeout``, a closed SSH session)
end a job as a Ctrl-C does.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

try:  # POSIX only
    import resource
except ImportError:  # pragma: no cover - Windows
    resource = None  # type: ignore[assignment]

PR_SET_PDEATHSIG = 1
#: How often (s) the parent-watch thread looks at the parent.
WATCH = 0.1


def _pdeathsig() -> bool:
    """Ask Linux to SIGKILL this process when the thread that started it ends."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _parent_alive(parent_pid: int, ppid: int) -> bool:
    if os.getppid() != ppid:  # re-parented: the parent has exited
        return False
    try:
        os.kill(parent_pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _watch(parent_pid: int, ppid: int) -> None:
    while _parent_alive(parent_pid, ppid):
        time.sleep(WATCH)
    os._exit(1)


def die_with_parent(parent_pid: int) -> None:
    """End this process when ``parent_pid`` (the ``lipro`` process) ends.

    PR_SET_PDEATHSIG on Linux when ``parent_pid`` is this process's own parent; a watch
    thread otherwise (another OS, or a child of a fork server). If the parent has already
    gone, exit now.
    """
    ppid = os.getppid()
    if ppid == parent_pid and _pdeathsig():
        if os.getppid() != parent_pid:  # it died before the kernel was told
            os._exit(1)
        return
    if not _parent_alive(parent_pid, ppid):
        os._exit(1)
    threading.Thread(
        target=_watch, args=(parent_pid, ppid), name="lipro-lifeline", daemon=True
    ).start()


#: What a worker interpreter runs first, with the standard library alone: it asks the
#: kernel for SIGKILL when its parent goes (or exits if the parent has already gone) before
#: the worker module's own imports, which take seconds on a loaded machine, then runs the
#: module as ``__main__`` with the parent's pid as its argument.
_BOOT = """\
import ctypes, os, runpy, signal, sys
parent = int(sys.argv[2])
if sys.platform.startswith("linux") and os.getppid() == parent:
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(1)
del sys.argv[0]
runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
"""


def worker_command(module: str) -> list[str]:
    """The command that starts ``module`` as a worker of this process: its ``main`` gets
    this process's pid as ``sys.argv[1]`` (for ``die_with_parent``), and the process is
    tied to this one from its first statement. ``-P``: no module from the current folder
    (a ``pyclipper.py`` there) is imported."""
    return [sys.executable, "-P", "-c", _BOOT, module, str(os.getpid())]


def end_child(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """End a child process now (SIGTERM, then SIGKILL after ``timeout`` s; what it is
    doing is not waited for) and close its pipes."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    for pipe in (proc.stdin, proc.stdout):  # a thread reading one gets EOF first
        if pipe is not None:
            with contextlib.suppress(OSError):
                pipe.close()


def limit_cpu(seconds: float) -> None:
    """Let this process use at most ``seconds`` more CPU time (SIGXCPU, 5 s later SIGKILL)."""
    if resource is None or not seconds:
        return
    soft = math.ceil(sum(os.times()[:2]) + seconds)
    _, hard = resource.getrlimit(resource.RLIMIT_CPU)
    if hard == resource.RLIM_INFINITY:
        hard = soft + 5
    resource.setrlimit(resource.RLIMIT_CPU, (min(soft, hard), hard))


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: the job ends as after a Ctrl-C (safe stop, children ended)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def stopped_by(exc: KeyboardInterrupt) -> str:
    """``Ctrl-C``, ``SIGTERM`` or ``SIGHUP``: what stopped a job, for its messages."""
    return str(exc) if isinstance(exc, Terminated) else "Ctrl-C"


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated(signum)


@contextlib.contextmanager
def termination_stops() -> Iterator[None]:
    """In the main thread: SIGTERM and SIGHUP raise Terminated for the block, as SIGINT
    raises KeyboardInterrupt; the previous handlers come back after it.

    A shell starts a background job (``lipro run … &``, a script, nohup) with SIGINT
    ignored, and Python keeps that; in the block SIGINT raises KeyboardInterrupt again, so
    ``kill -INT`` stops a job (a printer made safe) as Ctrl-C does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {}
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        before[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)
    for name in ("SIGTERM", "SIGHUP"):
        signum = getattr(signal, name, None)
        if signum is not None:
            before[signum] = signal.signal(signum, _raise_terminated)
    try:
        yield
    finally:
        for signum, handler in before.items():
            signal.signal(signum, handler)
