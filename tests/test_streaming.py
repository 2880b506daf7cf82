"""Streaming a job through LineSender: every fault recovered, nothing lost or doubled."""

import time

import pytest
from lipro_sim.faults import Faults
from lipro_sim.marlin import VirtualMarlin
from lipro_sim.ports import VirtualPort, open_sim_port

from lipro_core.errors import MachineError
from lipro_core.printer import LineSender, frame, strip_comment

FAST = dict(timeout=0.1, poll=0.005, boot_quiet=0.02, resend_grace=0.01, connect_timeout=2.0)


def make_job(n: int) -> list[str]:
    """A G-code job with comments, blank lines, layer changes, fan and extrusion."""
    out = ["M83", "G28", "G92 E0", "M106 S0", ""]
    for i in range(n):
        if i % 250 == 0:
            out += [f";LAYER:{i // 250}", f"G1 Z{0.2 + 0.2 * (i // 250):.2f} F600"]
        out.append(
            f"G1 X{10 + (i * 37) % 180}.{i % 10} Y{10 + (i * 53) % 160} E0.0{i % 7} F2400"
            + (" ; perimeter" if i % 5 == 0 else "")
        )
        if i == 1000:
            out.append("M106 S255")
    return out


def expected(job):
    return [c for c in map(strip_comment, job) if c]


def stream(port, job, **options):
    sender = LineSender(port, **{**FAST, **options})
    sender.connect()
    for line in job:
        sender.send(line)
    assert sender.wait_idle(timeout=30)
    return sender


JOB = make_job(4000)
N = len(expected(JOB))


@pytest.mark.parametrize(
    "faults, stat, count",
    [
        ("", "resends", 0),
        ("checksum_error=97", "resends", N // 97),
        ("resend_every=101", "resends", N // 101),
        ("resend_no_ok=103", "resends", N // 103),
        ("double_resend=107", "duplicate_resends", N // 107),
        ("lost_ok=809", "pokes", N // 809),
        ("no_line_number=113", "resends", N // 113),
        ("busy=127", "busy", 3 * (N // 127)),
        ("slow_ack=131", "resends", 0),
        ("garbage=137", "resends", 0),
        ("short_writes=5", "resends", 0),
        ("ok_after_resend=false&checksum_error=89", "resends", N // 89),
    ],
)
def test_each_fault_streams_identically(faults, stat, count):
    port = open_sim_port("sim:?" + faults, {})
    sender = stream(port, JOB)
    assert port.printer.job_log() == expected(JOB)
    assert getattr(sender.stats, stat) == count
    assert sender.confirmed == N and sender.stats.lines == N


@pytest.mark.parametrize("window", [2, 4])
def test_window_with_mixed_faults(window):
    port = open_sim_port(
        "sim:?checksum_error=97&resend_every=211&lost_ok=503&double_resend=307"
        "&no_line_number=401&resend_no_ok=601&busy=157",
        {},
    )
    stream(port, JOB, window=window)
    assert port.printer.job_log() == expected(JOB)


def test_busy_keepalive_extends_the_timeout():
    port = VirtualPort(VirtualMarlin(Faults(busy=(20,), busy_count=6, busy_interval=0.06)))
    sender = stream(port, JOB[:60], timeout=0.3)  # 0.36 s of work, a busy line every 0.06 s
    assert sender.stats.pokes == 0 and sender.stats.busy == 6
    assert port.printer.job_log() == expected(JOB[:60])


def test_slow_ack_without_keepalive_is_poked_and_recovered():
    port = VirtualPort(VirtualMarlin(Faults(slow_ack=(20,), slow_ack_delay=0.4)))
    sender = stream(port, JOB[:60])
    assert sender.stats.pokes >= 1
    assert port.printer.job_log() == expected(JOB[:60])
    assert "M105" in port.printer.wire_in  # the unnumbered poke went out


def test_long_running_commands_are_not_poked():
    job = ["G1 X1", "G28", "G1 X2"]
    port = VirtualPort(VirtualMarlin(Faults(slow_ack=(2,), slow_ack_delay=0.4)))
    sender = stream(port, job, long_timeout=5.0)
    assert sender.stats.pokes == 0 and port.printer.job_log() == job


def test_fatal_error_stops_the_job():
    port = open_sim_port("sim:?fatal=150", {})
    with pytest.raises(MachineError, match=r"fatal error: 'Thermal Runaway, system stopped!"):
        stream(port, JOB[:400])
    assert len(port.printer.job_log()) == 149


def test_m112_in_the_job_is_fatal():
    port = open_sim_port("sim", {})
    with pytest.raises(MachineError, match="Printer halted. kill"):
        stream(port, ["G28", "M112", "G1 X5"])


def test_disconnect_is_a_machine_error():
    port = open_sim_port("sim:?disconnect_after=300", {})
    with pytest.raises(MachineError, match="lost the connection to the printer on printer"):
        stream(port, JOB)


def test_a_printer_that_stops_answering_gives_up_cleanly():
    port = VirtualPort(VirtualMarlin(Faults(lost_ok=tuple(range(30, 100)))))
    sender = LineSender(port, **{**FAST, "max_pokes": 2})
    sender.connect()
    port.printer.state.halted = True  # silent from now on, as after a crash
    with pytest.raises(MachineError, match=r"stopped answering: no reply .* even to 2 M105"):
        for line in JOB:
            sender.send(line)
        sender.wait_idle()
    with pytest.raises(MachineError, match="stopped answering"):
        sender.send("G1 X1")  # stays dead


def test_sender_strips_comments_and_refuses_stars():
    port = open_sim_port("sim", {})
    sender = LineSender(port, **FAST)
    sender.connect()
    assert sender.send("; only a comment") is None
    assert sender.send("G1 X1 ; move") == 1
    with pytest.raises(MachineError, match="may not contain"):
        sender.send("M117 a*b")
    sender.wait_idle()
    assert port.printer.wire_in[-1] == frame(1, "G1 X1")


# -- scripted printers for the protocol's corner cases --------------------------------------


class Scripted:
    """A serial-like port whose answers come from ``respond(line) -> list of lines``."""

    def __init__(self, respond, banner=("start",)):
        self.respond = respond
        self.timeout = 0.01
        self.wire = []
        self.out = [(b + "\n").encode() for b in banner]

    def write(self, data):
        for line in bytes(data).decode().splitlines():
            if line:
                self.wire.append(line)
                self.out += [(r + "\n").encode() for r in self.respond(line)]
        return len(data)

    def readline(self):
        if self.out:
            return self.out.pop(0)
        time.sleep(self.timeout)
        return b""

    @property
    def in_waiting(self):
        return sum(map(len, self.out))

    def close(self):
        pass


def number(line):
    return int(line[1:].split()[0]) if line.startswith("N") else None


def marlin_like(hooks):
    """Marlin's checks, with ``hooks[n](line)`` overriding the answer to line n once."""
    state = {"last": 0}

    def respond(line):
        n = number(line)
        if n is None:
            return ["ok T:20.0 /0.0 B:20.0 /0.0 @:0 B@:0"] if line == "M105" else ["ok"]
        if "M110" in line:
            state["last"] = n
            return ["ok"]
        if n in hooks:
            return hooks.pop(n)(state)
        if n != state["last"] + 1:
            return [
                f"Error:Line Number is not Last Line Number+1, Last Line: {state['last']}",
                f"Resend: {state['last'] + 1}",
                "ok",
            ]
        state["last"] = n
        return ["ok"]

    return respond


def run_scripted(port, lines, **options):
    sender = LineSender(port, **{**FAST, **options})
    sender.connect()
    for line in lines:
        sender.send(line)
    sender.wait_idle(timeout=5)
    return sender


def accepted(port):
    """The numbered lines the scripted printer took, by number (last copy wins)."""
    seen = {}
    last = 0
    for line in port.wire:
        n = number(line)
        if n is not None and "M110" not in line and n == last + 1:
            seen[n] = line.split(" ", 1)[1].rsplit("*", 1)[0]
            last = n
        elif n is not None and "M110" in line:
            last = n
    return [seen[k] for k in sorted(seen)]


def test_resend_for_a_line_not_sent_yet_is_ignored():
    def spurious(state):
        state["last"] = 2
        return ["ok", "Resend: 3", "ok"]  # asks for the next line: nothing is missing

    port = Scripted(marlin_like({2: spurious}))
    sender = run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"])
    assert [number(w) for w in port.wire if number(w)] == [1, 2, 3]
    assert sender.stats.resends == 0 and accepted(port) == ["G1 X1", "G1 X2", "G1 X3"]


def test_resend_beyond_what_was_sent_is_fatal():
    def ahead(state):
        state["last"] = 2
        return ["Resend: 9", "ok"]

    port = Scripted(marlin_like({2: ahead}))
    with pytest.raises(MachineError, match="asked for line 9, but only 2 lines were sent"):
        run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"])


def test_resend_older_than_the_history_is_fatal():
    port = Scripted(marlin_like({30: lambda state: ["Resend: 2", "ok"]}))
    with pytest.raises(MachineError, match="line 2 again, which is no longer in the 10-line"):
        run_scripted(port, [f"G1 X{i}" for i in range(40)], history=10)


def test_error_without_resend_then_silence_is_resent():
    port = Scripted(marlin_like({3: lambda state: ["Error:checksum mismatch, Last Line: 2"]}))
    sender = run_scripted(port, [f"G1 X{i}" for i in range(6)])
    assert accepted(port) == [f"G1 X{i}" for i in range(6)]
    assert sender.stats.errors == 1 and sender.stats.resends == 1


def test_rs_short_form_and_resend_without_ok():
    port = Scripted(marlin_like({2: lambda state: ["rs 2"]}))
    sender = run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"], ok_after_resend=False)
    assert accepted(port) == ["G1 X1", "G1 X2", "G1 X3"] and sender.stats.resends == 1


def test_wait_releases_a_lost_ok_without_poking():
    def lost(state):
        state["last"] = 2
        return ["wait"]  # ok lost, then the idle printer says so

    port = Scripted(marlin_like({2: lost}))
    sender = run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"])
    assert sender.stats.pokes == 0 and accepted(port) == ["G1 X1", "G1 X2", "G1 X3"]


def test_echo_and_temperature_lines_are_read():
    def chatty(state):
        state["last"] = 1
        return ["echo:Settings Stored", "T:180.5 /200.0 B:59.0 /60.0 @:127", "ok"]

    port = Scripted(marlin_like({1: chatty}))
    sender = run_scripted(port, ["M109 S200"])
    assert sender.temperatures["T"] == (180.5, 200.0) and sender.temperatures["B"] == (59.0, 60.0)
    assert "echo:Settings Stored" in sender.messages


@pytest.mark.parametrize(
    "reply, match",
    [
        ("!! Heater decoupled", "fatal error: '!! Heater decoupled'"),
        ("Error:MINTEMP triggered, system stopped! Heater_ID: bed", "MINTEMP"),
        ("Error:Printer stopped due to errors. Fix the error and use M999", "Printer stopped"),
        ("start", "restarted in the middle of the job"),
    ],
)
def test_fatal_replies(reply, match):
    port = Scripted(marlin_like({2: lambda state: [reply]}))
    with pytest.raises(MachineError, match=match):
        run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"])


def test_partial_lines_from_readline_are_joined():
    class Fragmented(Scripted):
        def readline(self):
            if self.out and len(self.out[0]) > 2:
                head, self.out[0] = self.out[0][:2], self.out[0][2:]
                return head
            return super().readline()

    port = Fragmented(marlin_like({2: lambda state: ["Resend: 2", "ok"]}))
    run_scripted(port, ["G1 X1", "G1 X2", "G1 X3"])
    assert accepted(port) == ["G1 X1", "G1 X2", "G1 X3"]


def test_garbage_port_is_a_clear_error():
    port = Scripted(lambda line: ["\x8f\x93~#\x01"], banner=["\x8f\xfe\x13"] * 5)
    with pytest.raises(MachineError, match=r"answers but not in Marlin's protocol .* baud rate"):
        LineSender(port, **{**FAST, "connect_timeout": 0.4}).connect()


def test_printable_nonsense_is_a_clear_error():
    port = Scripted(lambda line: ["HELLO FROM A MODEM"], banner=())
    with pytest.raises(MachineError, match="answers but not in Marlin's protocol"):
        LineSender(port, **{**FAST, "connect_timeout": 0.4}).connect()


def test_silent_port_is_a_clear_error():
    port = Scripted(lambda line: [], banner=())
    with pytest.raises(MachineError, match=r"no answer from a printer on printer within 0.5 s"):
        LineSender(port, **{**FAST, "connect_timeout": 0.5}).connect()


def test_partial_writes_are_completed():
    class Trickle(Scripted):
        def write(self, data):
            chunk = bytes(data)[:3]
            self.buf = getattr(self, "buf", b"") + chunk
            if b"\n" in self.buf:
                *lines, self.buf = self.buf.split(b"\n")
                super().write(b"\n".join(lines) + b"\n")
            return len(chunk)

    port = Trickle(marlin_like({}))
    run_scripted(port, ["G1 X1 Y2 Z3", "G1 X4"])
    assert accepted(port) == ["G1 X1 Y2 Z3", "G1 X4"]


def test_marks_come_back_once_the_printer_confirmed_every_line_before_them():
    """``mark``/``acknowledged``: what tells a layer done (PrinterSink, the print server)."""
    port = VirtualPort(VirtualMarlin(Faults(banner=False, resend_every=7)))
    sender = LineSender(port, **FAST)
    sender.connect()
    for tag in ("a", "b", "c"):
        for k in range(20):
            sender.send(f"G1 X{k} F600")
        sender.mark(tag)
    done = sender.acknowledged()
    assert done == ["a", "b"] and sender.confirmed < sender.sent  # c's last line in flight
    assert sender.wait_idle(timeout=30) and sender.acknowledged() == ["c"]
    assert sender.acknowledged() == [] and sender.stats.resends > 0
