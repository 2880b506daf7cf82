"""A long run: >100,000 lines to the virtual printer with a fault every few hundred lines."""

import pytest
from lipro_sim.ports import open_sim_port

from lipro_core.printer import LineSender, strip_comment

FAULTS = (
    "checksum_error=397&resend_every=1201&resend_no_ok=2003&double_resend=1601"
    "&lost_ok=2999&no_line_number=1409&busy=907&slow_ack=1303&garbage=3001"
)


def job(layers: int, per_layer: int):
    yield from ("M83", "G28", "G92 E0", "M104 S200", "M140 S60", "M190 S60", "M109 S200")
    for k in range(layers):
        yield f";LAYER:{k}"
        yield f"G1 Z{0.2 * (k + 1):.2f} F600"
        for i in range(per_layer):
            yield f"G1 X{20 + (i * 37 + k) % 160}.{i % 10} Y{20 + (i * 53) % 160} E0.0{i % 9} F2400"
    yield from ("M104 S0", "M140 S0", "M84")


@pytest.mark.slow
def test_long_run_with_faults_is_identical():
    lines = list(job(210, 500))
    commands = [c for c in map(strip_comment, lines) if c]
    assert len(commands) > 100_000
    port = open_sim_port("sim:?" + FAULTS, {})
    sender = LineSender(port, timeout=0.05, poll=0.005, boot_quiet=0.02, resend_grace=0.01)
    sender.connect()
    for line in lines:
        sender.send(line)
    assert sender.wait_idle(timeout=120)
    assert port.printer.job_log() == commands
    n = len(commands)
    s = sender.stats
    # Each double resend is one rewind plus one ignored duplicate.
    assert s.resends == n // 397 + n // 1201 + n // 2003 + n // 1409 + n // 1601
    assert s.duplicate_resends == n // 1601 and s.pokes == n // 2999
    # Injected busy lines, plus 19 keep-alives while M190 heats the bed 20 -> 59 degC.
    assert s.busy == 3 * (n // 907) + 19
    assert port.printer.state.nozzle_target == 0.0
