"""ASGI middleware: a request body size limit (413 Payload Too Large)."""

from __future__ import annotations

import json


class BodySizeLimit:
    """Reject bodies over ``max_bytes``: by Content-Length up front, or while streaming (chunked uploads)."""

    def __init__(self, app, max_bytes: int):
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    too_big = int(value) > self.max_bytes
                except ValueError:
                    too_big = False
                if too_big:
                    return await _reply_413(send, self.max_bytes)
        seen = 0
        started = False

        async def limited_receive():
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max_bytes:
                    raise _TooLarge()
            return msg

        async def tracking_send(msg):
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started:
                await _reply_413(send, self.max_bytes)


class _TooLarge(Exception):
    pass


async def _reply_413(send, limit: int) -> None:
    body = json.dumps(
        {
            "detail": f"request body larger than {limit} bytes, this service's limit (GRASPGRID_MAX_BODY_BYTES): "
            "send a smaller mesh, or ask the operator to raise GRASPGRID_MAX_BODY_BYTES"
        }
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), (b"connection", b"close")],
        }
    )
    await send({"type": "http.response.body", "body": body})
