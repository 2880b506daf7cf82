"""The API's guard (ASGI middleware): the key on every ``/api`` path (``X-Api-Key`` or
``Authorization: Bearer``; a WebSocket may give ``?key=``) and the request body size limit
(``--max-upload``). ``/`` and ``/static`` are the web page's and public."""

from __future__ import annotations

import hmac
import json
from typing import Any
from urllib.parse import parse_qs

from lipro_web import files
from lipro_web.errors import TooLarge


class Guard:
    """ASGI middleware: the key on every /api path, and the request body size limit."""

    def __init__(self, app: Any, server: Any):
        self.app = app
        self.server = server

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket") or not scope["path"].startswith("/api"):
            await self.app(scope, receive, send)
            return
        if not self._authorised(scope):
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 4401})
                return
            await _send_error(send, 401, "missing or wrong API key: send X-Api-Key: KEY")
            return
        if scope["type"] == "http":
            limit = self.server.max_upload
            length = _header(scope, b"content-length")
            if length is not None and length.isdigit() and int(length) > limit:
                await _send_error(send, 413, files.too_large(limit))
                return
            receive = _limited(receive, limit)
        await self.app(scope, receive, send)

    def _authorised(self, scope) -> bool:
        given = _header(scope, b"x-api-key")
        if given is None:
            auth = _header(scope, b"authorization") or ""
            if auth.lower().startswith("bearer "):
                given = auth[7:].strip()
        if given is None and scope["type"] == "websocket":
            query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
            given = (query.get("key") or [None])[0]
        if given is None:
            return False
        return hmac.compare_digest(given.encode(), self.server.key.encode())


def _header(scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return value.decode("latin-1")
    return None


def _limited(receive, limit: int):
    seen = 0

    async def wrapped():
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > limit:
                raise TooLarge(files.too_large(limit))
        return message

    return wrapped


async def _send_error(send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
