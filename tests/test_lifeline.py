"""No process outlives ``lipro``: SIGTERM, SIGHUP and SIGKILL of the parent during a runaway
script (the sandbox child) and during planning (FFF workers) leave nothing behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

LIPRO = str(Path(sys.executable).with_name("lipro"))
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None and st[1] == pid and st[0] != "Z":
                found.append(int(entry.name))
    return found


def _alive(pids: list[int]) -> list[int]:
    return [p for p in pids if (st := _stat(p)) is not None and st[0] != "Z"]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _wait_for_children(proc: subprocess.Popen, want: int, marker: str = "") -> list[int]:
    end = time.monotonic() + 60
    while time.monotonic() < end:
        kids = [k for k in _children(proc.pid) if marker in _cmdline(k)]
        if len(kids) >= want:
            return kids
        assert proc.poll() is None, "lipro ended before it started the children"
        time.sleep(0.05)
    raise AssertionError(f"lipro started {len(_children(proc.pid))} children, expected {want}")


def _start(tmp_path: Path, *args: str) -> subprocess.Popen:
    """``lipro run ARGS -o TMP/out.gcode``, stderr into TMP/stderr (a pipe would be held
    open by an orphan)."""
    with open(tmp_path / "stderr", "w") as err:
        return subprocess.Popen(
            [LIPRO, "run", "--tech", "fff", *args, "-o", str(tmp_path / "out.gcode")],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )


def _kill_and_check(proc: subprocess.Popen, kids: list[int], signum: int) -> str:
    """Send ``signum`` to lipro; its children must be gone 2 s after it ended; its stderr."""
    os.kill(proc.pid, signum)
    try:
        proc.wait(timeout=10)  # the parent is reaped, as a shell would
        end = time.monotonic() + 2.0
        while _alive(kids) and time.monotonic() < end:
            time.sleep(0.02)
        left = _alive(kids)
    finally:
        for pid in _alive(kids):  # do not leave them to the rest of the suite
            os.kill(pid, signal.SIGKILL)
    assert left == [], f"{len(left)} of {len(kids)} children outlived lipro by 2 s"
    return (Path(proc.args[-1]).parent / "stderr").read_text()


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_runaway_script_ends_with_lipro(tmp_path: Path, signum: int) -> None:
    loop = tmp_path / "loop.p3d"
    loop.write_text("from lipro_core import *\nwhile True:\n    pass\n")
    proc = _start(tmp_path, str(loop))
    kids = _wait_for_children(proc, 1)
    time.sleep(0.3)  # the script is running
    err = _kill_and_check(proc, kids, signum)
    if signum != signal.SIGKILL:
        name = signal.Signals(signum).name
        assert (proc.returncode, err) == (128 + signum, f"lipro: error: interrupted ({name})\n")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL])
def test_planning_workers_end_with_lipro(tmp_path: Path, signum: int) -> None:
    proc = _start(tmp_path, str(EXAMPLES / "impeller.p3d"), "--set", "workers=2", "-q")
    # the one planning worker (lipro plans too)
    kids = _wait_for_children(proc, 1, "lipro_fff.workers")
    time.sleep(0.5)  # planning
    assert proc.poll() is None, "the job finished before the signal; use a longer model"
    err = _kill_and_check(proc, kids, signum)
    if signum == signal.SIGTERM:
        assert proc.returncode == 128 + signum
        assert err.startswith("lipro: error: stopped by SIGTERM after "), err


def test_a_worker_is_tied_to_its_parent_before_its_own_imports(tmp_path: Path) -> None:
    """``worker_command``: a parent SIGKILLed while its worker still imports (seconds on a
    loaded machine) leaves no worker behind; the worker gets the parent's pid."""
    (tmp_path / "slowworker.py").write_text(
        "import os, sys, time\n"
        "here = os.path.dirname(__file__)\n"
        "open(os.path.join(here, 'argv.part'), 'w').write(sys.argv[1])\n"
        "os.replace(os.path.join(here, 'argv.part'), os.path.join(here, 'argv'))  # whole\n"
        "time.sleep(30)  # its imports\n"
    )
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import subprocess, time\n"
            "from lipro_core.lifeline import worker_command\n"
            "subprocess.Popen(worker_command('slowworker'))\n"
            "print(flush=True); time.sleep(60)\n",
        ],
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
        stdout=subprocess.PIPE,
    )
    parent.stdout.readline()
    end = time.monotonic() + 60
    while not (tmp_path / "argv").exists() and time.monotonic() < end:
        time.sleep(0.02)
    assert (tmp_path / "argv").read_text() == str(parent.pid)
    kids = _children(parent.pid)
    assert len(kids) == 1 and "slowworker" in _cmdline(kids[0])
    parent.kill()
    parent.wait()
    end = time.monotonic() + 2.0
    while _alive(kids) and time.monotonic() < end:
        time.sleep(0.02)
    left = _alive(kids)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert left == [], "the worker outlived its parent by 2 s"


def test_sigint_stops_a_job_started_with_it_ignored() -> None:
    """A shell starts a background job with SIGINT ignored (inherited across exec); in
    ``termination_stops`` it raises KeyboardInterrupt, and is ignored again after."""
    from lipro_core.lifeline import termination_stops

    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with pytest.raises(KeyboardInterrupt), termination_stops():
            assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)  # interrupted at once
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
