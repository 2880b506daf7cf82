"""What keeps the workshop page quick: answers sent at once, layers planned ahead while idle."""

from __future__ import annotations

import asyncio
import json
import shutil
import socket
import threading
from pathlib import Path

import pytest
from lipro_web import ahead, preview
from lipro_web.app import create_app
from lipro_web.config import load_printers
from lipro_web.layers import layer_json
from lipro_web.preview import Query, Work
from lipro_web.server import Server, listen
from starlette.testclient import TestClient

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
KEY = "test-key-pagefast"


def test_the_servers_connections_send_small_answers_at_once():
    # an answer's body must not wait for the client's delayed ACK (40 ms on a kept-alive
    # connection): asyncio sets TCP_NODELAY on a connection only for protocol IPPROTO_TCP
    async def accepted_nodelay() -> tuple[int, int]:
        got: asyncio.Future = asyncio.get_running_loop().create_future()

        def connected(reader, writer):
            sock = writer.get_extra_info("socket")
            got.set_result((sock.proto, sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)))
            writer.close()

        sock = listen("127.0.0.1", 0)
        server = await asyncio.start_server(connected, sock=sock)
        async with server:
            _, writer = await asyncio.open_connection(*sock.getsockname())
            result = await asyncio.wait_for(got, 10)
            writer.close()
        return result

    proto, nodelay = asyncio.run(accepted_nodelay())
    assert proto == socket.IPPROTO_TCP
    assert nodelay != 0


def test_the_walk_goes_outward_in_blocks_each_upward_and_covers_every_layer_once():
    assert ahead.BLOCK == 8
    assert list(ahead.order(20, 30)) == [
        *range(20, 28), *range(12, 20), 28, 29, *range(4, 12), *range(0, 4)
    ]  # fmt: skip
    assert list(ahead.order(3, 12)) == [*range(3, 11), 0, 1, 2, 11]
    assert list(ahead.order(10, 200, 12)) == [*range(10, 18), 2, 3, 4, 5]
    for n in (1, 7, 8, 9, 41):
        for k in range(n):
            assert sorted(ahead.order(k, n)) == list(range(n))


class Fake:
    """A Work of ``layer_count`` layers whose answers are the layers' numbers."""

    def __init__(self, n: int):
        self.layer_count = n
        self.made: list[int] = []


def test_nothing_is_planned_ahead_while_a_request_runs():
    work = Fake(12)
    a = ahead.Ahead(lambda w, k: w.made.append(k), lambda w, k: k in w.made)
    with a.serving():
        a.after(work, 3)
        assert not a.idle(timeout=0.3)  # waiting for the request to end
        assert work.made == []
    assert a.idle(timeout=30)
    assert work.made == list(ahead.order(3, 12))
    assert a.planned == 12


def test_a_newer_layer_restarts_the_walk_from_it_and_made_layers_are_not_made_again():
    work = Fake(20)
    started, go = threading.Event(), threading.Event()

    def make(w, k):
        if not w.made:
            started.set()
            go.wait(30)
        w.made.append(k)

    a = ahead.Ahead(make, lambda w, k: k in w.made, limit=10)
    a.after(work, 5)
    assert started.wait(30)
    a.after(work, 15)  # the page jumped while layer 5 was being planned
    go.set()
    assert a.idle(timeout=30)
    assert work.made == [5, *[k for k in ahead.order(15, 20, 10) if k != 5]]
    assert work.made[1:] == [15, 16, 17, 18, 19, 7, 8, 9, 10, 11]


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    base = tmp_path_factory.mktemp("pagefast")
    (base / "root").mkdir()
    (base / "data").mkdir()
    shutil.copy(EXAMPLES / "impeller.p3d", base / "root" / "impeller.p3d")
    server = Server(base / "root", base / "data", load_printers(None), KEY)
    with TestClient(create_app(server), headers={"X-Api-Key": KEY}) as c:
        yield c


def test_the_layers_around_an_answered_one_are_planned_ahead_exactly_as_asked_for(client):
    q = "tech=fff&set=layer_height=0.4"
    url = f"/api/v1/preview/layer/impeller.p3d?{q}&k="
    first = client.get(url + "60")
    assert first.status_code == 200 and first.headers["content-type"] == "application/json"
    state = client.app.state
    assert state.ahead.idle(timeout=300)
    (work,) = state.workshop._items.values()
    assert work.layer_count == 100
    around = list(ahead.order(60, 100, preview.AHEAD))
    assert around[:3] == [60, 61, 62] and len(around) == 64
    assert [k for k in range(100) if work.answered(("layer", k))] == sorted(around)
    assert state.ahead.planned == 63  # layer 60 was the request's own
    assert not work.answered(("layer", 20))  # outside the walk: planned on request
    # a layer planned ahead (below the one asked for, after a jump) is the same answer,
    # byte for byte, as a Work that plans it alone on its first request
    fresh = Work(work.path, Query(tech="fff", overrides=("layer_height=0.4",)))
    fresh.load("impeller.p3d")
    for k in (52, 67, 92):
        got = client.get(url + str(k))
        assert got.content == work.answer(("layer", k), lambda: b"")
        assert got.json() == json.loads(json.dumps(layer_json(fresh, k)))
        assert got.json()["index"] == k and got.json()["paths"]["external_perimeter"]
    assert client.get(url + "20").json() == json.loads(json.dumps(layer_json(fresh, 20)))
    assert state.ahead.idle(timeout=300)  # (its walk ends here, not in the next tests)


def test_stopping_ends_the_walk_after_the_layer_being_planned():
    work = Fake(40)
    started, go = threading.Event(), threading.Event()

    def make(w, k):
        started.set()
        go.wait(30)
        w.made.append(k)

    a = ahead.Ahead(make, lambda w, k: k in w.made)
    a.after(work, 10)
    assert started.wait(30)
    a.stop()
    go.set()
    a.close()
    assert a.idle(timeout=0) and work.made == [10]
    a.after(work, 30)  # a new walk after it
    assert a.idle(timeout=30)
    assert work.made == [10, *[k for k in ahead.order(30, 40) if k != 10]]
