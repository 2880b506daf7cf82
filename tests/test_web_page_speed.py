"""What keeps the workshop page quick: answers sent at once, layers planned ahead while idle."""

from __future__ import annotations

import asyncio
import socket

from lipro_web.server import listen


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
