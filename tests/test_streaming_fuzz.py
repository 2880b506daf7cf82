"""The sender fuzzed with random and malformed printer replies, and its framing round trip."""

import threading

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lipro_sim.ports import open_sim_port

from lipro_core.errors import MachineError
from lipro_core.printer import LineSender, strip_comment

FAST = dict(
    timeout=0.02,
    poll=0.002,
    boot_quiet=0.005,
    resend_grace=0.005,
    connect_timeout=0.3,
    max_pokes=2,
    long_timeout=0.05,
    max_noise=20,
)

PROTOCOL = st.sampled_from(
    [
        "ok",
        "ok T:20.0 /0.0 B:20.0 /0.0 @:0 B@:0",
        "ok N5 P15 B3",
        "wait",
        "echo:busy: processing",
        "busy: processing",
        "echo:Unknown command",
        "start",
        "!!",
        "Error:Printer halted. kill() called!",
        "Error:checksum mismatch, Last Line: 3",
        "Error:No Line Number with checksum",
        "T:200 /200",
        "",
        "Resend:",
        "Error:",
        "ok ok",
        "Resend: 1 ok",
    ]
)
REPLY = st.one_of(
    PROTOCOL,
    st.integers(-3, 60).map(lambda k: f"Resend: {k}"),
    st.integers(0, 60).map(lambda k: f"rs N{k}"),
    st.integers(-2, 60).map(
        lambda k: f"Error:Line Number is not Last Line Number+1, Last Line: {k}"
    ),
    st.text(max_size=30),
    st.binary(max_size=30).map(lambda b: b.decode("latin-1")),
)


class Fuzzed:
    """Answers each written line with the next batch of scripted replies, then either
    behaves like Marlin (strict line numbers) or goes silent."""

    def __init__(self, script, tail):
        self.script = list(script)
        self.tail = tail
        self.timeout = 0.002
        self.out = []
        self.last = 0
        self.accepted = []

    def write(self, data):
        for line in bytes(data).decode("ascii", "replace").splitlines():
            if line:
                self._line(line)
        return len(data)

    def _line(self, line):
        n = None
        if line.startswith("N"):
            try:
                n = int(line[1:].split()[0])
            except ValueError:
                n = None
        took = n is not None and ("M110" in line or n == self.last + 1)
        if took:
            self.last = n
            if "M110" not in line:
                self.accepted.append((n, line.split(" ", 1)[1].rsplit("*", 1)[0]))
        if self.script:
            replies = self.script.pop(0)
        elif self.tail == "silent":
            replies = []
        elif n is not None and not took:
            replies = [f"Resend: {self.last + 1}", "ok"]
        else:
            replies = ["ok"]
        for r in replies:
            self.out.append(r.encode("latin-1", "replace") + b"\n")

    def readline(self):
        if self.out:
            return self.out.pop(0)
        threading.Event().wait(self.timeout)
        return b""

    @property
    def in_waiting(self):
        return len(self.out)

    def close(self):
        pass


def run_bounded(fn, limit=20.0):
    """Run ``fn`` in a thread; it must finish (the sender never hangs)."""
    result = {}

    def target():
        try:
            result["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - reported to the test below
            result["error"] = e

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(limit)
    assert not t.is_alive(), "the sender hung"
    return result


JOB = [f"G1 X{i} Y{i % 7}" for i in range(1, 41)]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    script=st.lists(st.lists(REPLY, max_size=4), max_size=30),
    tail=st.sampled_from(["marlin", "silent"]),
    window=st.sampled_from([1, 2, 4]),
)
def test_sender_survives_any_replies(script, tail, window):
    port = Fuzzed([["ok"]] + script, tail)  # the first answer completes the handshake

    def job():
        sender = LineSender(port, window=window, **FAST)
        sender.connect()
        for line in JOB:
            sender.send(line)
        return sender.wait_idle(timeout=10)

    result = run_bounded(job)
    error = result.get("error")
    assert error is None or isinstance(error, MachineError), repr(error)
    if error is None:
        assert result["value"] is True
    if error is None and tail == "marlin":
        # Whatever the script said, the strict line-number check kept the job intact.
        numbers = [n for n, _ in port.accepted]
        assert numbers == sorted(set(numbers))
        taken = [cmd for _, cmd in port.accepted]
        assert taken == JOB[: len(taken)]


COMMAND = st.text(
    alphabet=st.characters(min_codepoint=32, max_codepoint=126, blacklist_characters="*;()"),
    min_size=1,
    max_size=40,
).map(lambda s: "G1 " + s)


@settings(max_examples=40, deadline=None)
@given(st.lists(COMMAND, min_size=1, max_size=30))
def test_framing_round_trip(commands):
    port = open_sim_port("sim:?checksum_error=3&resend_every=5", {})
    sender = LineSender(port, **{**FAST, "timeout": 0.2, "connect_timeout": 2.0})
    sender.connect()
    for c in commands:
        sender.send(c)
    sender.wait_idle(timeout=10)
    assert port.printer.job_log() == [strip_comment(c) for c in commands]
