"""ASGI middleware: the gate every request passes before the application sees it.

:class:`RequestGate`, in this order, so each check bounds the work of the next:

1. **Authentication from the headers alone.** A protected path (``/v1/...``, and the OpenAPI
   schema unless docs are public) without ``Authorization: Bearer <token>`` gets 401 before a
   byte of its body is read, and the connection is closed: an unauthenticated request never
   costs more than its header parse.
2. **Size.** A ``Content-Length`` over ``max_bytes`` is 413 at once; a chunked body is counted
   while it arrives and refused the moment it passes the limit.
3. **Time.** The whole body must arrive within ``body_timeout_s`` of the first read; a slow or
   stalled body (a ``Content-Length: 1000`` that sends 5 bytes) is dropped with 408.
4. **One JSON rule.** A JSON body (``application/json``, ``+json``, or no content type) must
   parse, nest at most :data:`MAX_JSON_DEPTH` deep, and hold only finite numbers: NaN,
   ±Infinity and numbers that overflow a double (``1e999``) are 422 naming the field's path.
   Python's ``json`` accepts all of those, and a non-finite value then travels into the
   models, the specs and the error echo, which can't serialise it.

The body is then handed to the application unchanged. Responses pass through with one
rewrite: a redirect's absolute ``Location`` (Starlette's trailing-slash redirect copies the
request's ``Host`` header into it) becomes relative.
"""

from __future__ import annotations

import hmac
import json
import math
from collections.abc import Callable
from typing import Any

import anyio

MAX_JSON_DEPTH = 32  # the API's deepest body (an evaluation's robust spec) nests 3 levels
PUBLIC_PREFIXES = ("/healthz", "/readyz", "/ui", "/docs")  # no data behind them; the docs page fetches the schema with the token


def json_problem(body: bytes) -> str | None:
    """Why a JSON body breaks the API's JSON rule (too deep, a non-finite number), or None.

    A body that is not JSON at all is not judged here (a route that wants JSON reports it).
    """
    try:
        doc = json.loads(body)
    except RecursionError:
        return f"JSON nested deeper than {MAX_JSON_DEPTH} levels"
    except json.JSONDecodeError:
        return None
    except ValueError as e:  # not UTF-8 is not JSON; an integer of more than 4300 digits is
        return None if isinstance(e, UnicodeDecodeError) else f"JSON number not accepted: {e}"
    stack: list[tuple[Any, str, int]] = [(doc, "body", 1)]
    while stack:  # iterative: the depth is what is being checked
        v, path, depth = stack.pop()
        if isinstance(v, (dict, list)):
            if depth > MAX_JSON_DEPTH:
                return f"{path}: JSON nested deeper than {MAX_JSON_DEPTH} levels"
            items = v.items() if isinstance(v, dict) else enumerate(v)
            stack.extend((x, f"{path}.{k}" if isinstance(v, dict) else f"{path}[{k}]", depth + 1) for k, x in items)
        elif isinstance(v, float) and not math.isfinite(v):
            return f"{path}: {v!r} is not a finite number (NaN, Infinity and numbers beyond ±1.8e308 are refused)"
    return None


class RequestGate:
    """Authenticate, bound and check a request before the app runs (module docstring)."""

    def __init__(
        self,
        app,
        *,
        token: str | None,
        max_bytes: int,
        body_timeout_s: float,
        protected: Callable[[str], bool] | None = None,
    ):
        self.app = app
        self.token = token.encode() if token else None
        self.max_bytes = int(max_bytes)
        self.body_timeout_s = float(body_timeout_s)
        self.protected = protected or (lambda path: not path.startswith(PUBLIC_PREFIXES))

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        if self.token is not None and self.protected(scope["path"]) and not self._authorized(headers.get(b"authorization", b"")):
            return await reply(send, 401, "missing or wrong bearer token", [(b"www-authenticate", b"Bearer")])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await reply(send, 413, too_large(self.max_bytes))
        try:
            body, more = await self._read_body(receive)
        except _Disconnected:
            return None
        except _TooLarge:
            return await reply(send, 413, too_large(self.max_bytes))
        except TimeoutError:
            return await reply(
                send,
                408,
                f"the request body did not arrive within {self.body_timeout_s:g} s (GRASPGRID_BODY_TIMEOUT_S): "
                "send it in one go, or ask the operator to raise GRASPGRID_BODY_TIMEOUT_S",
            )
        if body and _is_json(headers.get(b"content-type")):
            problem = json_problem(body)
            if problem:
                return await reply(send, 422, problem, close=False)

        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": more}
            return await receive()  # http.disconnect, for handlers that watch for it

        async def relative_redirects(msg):
            if msg["type"] == "http.response.start" and 300 <= msg["status"] < 400:
                msg = {**msg, "headers": [(k, _relative(v) if k.lower() == b"location" else v) for k, v in msg.get("headers", [])]}
            await send(msg)

        return await self.app(scope, replay, relative_redirects)

    def _authorized(self, value: bytes) -> bool:
        scheme, _, credentials = value.partition(b" ")
        given = credentials.strip() if scheme.lower() == b"bearer" else b""
        assert self.token is not None
        return hmac.compare_digest(given, self.token)

    async def _read_body(self, receive) -> tuple[bytes, bool]:
        """The whole body (within the size and time limits); (bytes, more_body of the last message)."""
        parts: list[bytes] = []
        seen = 0
        with anyio.fail_after(self.body_timeout_s):
            while True:
                msg = await receive()
                if msg["type"] == "http.disconnect":
                    raise _Disconnected()
                chunk = msg.get("body", b"")
                seen += len(chunk)
                if seen > self.max_bytes:
                    raise _TooLarge()
                parts.append(chunk)
                if not msg.get("more_body", False):
                    return b"".join(parts), False


class _TooLarge(Exception):
    pass


class _Disconnected(Exception):
    pass


def _is_json(content_type: bytes | None) -> bool:
    if not content_type:
        return True  # FastAPI parses a body without a content type as JSON
    mime = content_type.split(b";")[0].strip().lower()
    return mime == b"application/json" or mime.endswith(b"+json")


def _relative(location: bytes) -> bytes:
    """``http://host/path?q`` -> ``/path?q`` (a path stays as it is)."""
    scheme, sep, rest = location.partition(b"://")
    if not sep or b"/" in scheme:
        return location
    slash = rest.find(b"/")
    return rest[slash:] if slash >= 0 else b"/"


def too_large(limit: int) -> str:
    return (
        f"request body larger than {limit} bytes, this service's limit (GRASPGRID_MAX_BODY_BYTES): "
        "send a smaller mesh, or ask the operator to raise GRASPGRID_MAX_BODY_BYTES"
    )


async def reply(send, status: int, detail: str, extra_headers: list[tuple[bytes, bytes]] | None = None, *, close: bool = True) -> None:
    """A JSON ``{"detail": ...}`` response; ``close``: the connection is not reused (its body may be unread)."""
    body = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *(extra_headers or [])]
    if close:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
