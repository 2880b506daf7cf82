"""Live events over the WebSocket: state changes, layers (coalesced, the latest wins), the
change's warning-free record, temperatures."""

import json
import os

import pytest
from lipro_web.config import Printer
from lipro_web.events import EventBus
from lipro_web.machine import GcodeMachine
from web_support import FAST, Live, pty_printer
from websockets.sync.client import connect

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal")


def test_events_follow_a_job_through_pause_change_and_resume(tmp_path, monkeypatch):
    monkeypatch.setattr(GcodeMachine, "sender_options", FAST)
    pty = pty_printer(slow_ack=1, slow_ack_delay=0.001)
    live = Live(tmp_path, {"p1": Printer("p1", "fff", "generic-marlin", pty.path, {})})
    messages = []
    try:
        url = live.url.replace("http", "ws") + "/api/v1/events?key=" + live.key
        with connect(url, open_timeout=5) as ws:
            hello = json.loads(ws.recv(timeout=5))
            assert hello["event"] == "hello" and hello["jobs"] == []
            assert hello["printers"][0]["state"] == "idle"
            job = live.post(
                "/api/v1/jobs",
                {"file": "cube.p3d", "printer": "p1", "layers": "0:6", "pause_at": 3},
            ).json
            while True:
                m = json.loads(ws.recv(timeout=30))
                messages.append(m)
                if m["event"] == "job" and m["job"]["state"] == "paused":
                    if not m["job"]["changes"]:  # paused: change the fan
                        r = live.patch(f"/api/v1/jobs/{job['id']}", {"settings": {"fan_speed": 50}})
                    else:  # the change's event: resume
                        r = live.post(f"/api/v1/jobs/{job['id']}/resume")
                    assert r.status == 200, r.body
                if m["event"] == "job" and m["job"]["state"] == "done":
                    m = json.loads(ws.recv(timeout=5))  # then the printer is idle again
                    assert m["event"] == "printer" and m["printer"]["state"] == "idle"
                    break
    finally:
        live.close()
        pty.stop()
    states = [m["job"]["state"] for m in messages if m["event"] == "job"]
    assert states == ["queued", "running", "paused", "paused", "running", "done"], states
    changed = [m["job"] for m in messages if m["event"] == "job"][3]
    assert changed["changes"] == [
        {"layer": 3, "params": {}, "settings": {"fan_speed": 50}, "warnings": []}
    ]
    layers = [m["layer"] for m in messages if m["event"] == "layer"]
    assert layers == sorted(set(layers)) and layers[-1] == 6  # in order, the latest wins
    assert 3 in layers  # the layer before the pause is reported before the pause
    printer_states = [m["printer"]["state"] for m in messages if m["event"] == "printer"]
    assert "printing" in printer_states and "paused" in printer_states
    temps = [m["temperatures"] for m in messages if m["event"] == "temperatures"]
    # the first report, during layer 0: the first layer's nozzle temperature, reached
    assert temps[0] == {"T": [210.0, 210.0], "B": [60.0, 60.0]}


def test_coalesced_events_keep_the_latest_and_the_order():
    import asyncio

    bus = EventBus()
    got = []

    async def main():
        bus.bind(asyncio.get_running_loop())
        q = bus.subscribe()

        def burst():
            for k in range(50):
                bus.publish({"event": "layer", "job": 1, "layer": k})
            bus.publish({"event": "job", "job": {"id": 1, "state": "done"}})
            for k in range(3):
                bus.publish({"event": "temperatures", "printer": "p", "temperatures": {"T": k}})

        burst()  # queued at once, handled in one turn of the loop
        while len(got) < 4:
            got.append(await asyncio.wait_for(q.get(), 2))

    asyncio.run(main())
    # the first layer at once; the latest, still pending, just before the job event; the
    # first temperatures at once, the latest when the interval ends
    assert [(m["event"], m.get("layer", m.get("temperatures"))) for m in got] == [
        ("layer", 0),
        ("layer", 49),
        ("job", None),
        ("temperatures", {"T": 0}),
    ]
