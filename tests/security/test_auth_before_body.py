"""Finding 6: bodies were read and parsed before authentication, with no read timeout — malformed JSON
without a token got a 422 with the parse detail instead of 401; unauthenticated 56 MB bodies slowed
/healthz; a request declaring ``Content-Length: 1000`` and sending 5 bytes was held open indefinitely.

Now the token is checked from the headers before a byte of the body is read (401 at once, connection
closed), and a body that does not arrive within GRASPGRID_BODY_TIMEOUT_S (this controller: 2 s) is 408.
"""

from __future__ import annotations

import socket
import time

import pytest

from tests.ray_helpers import TOKEN

from .conftest import BODY_TIMEOUT_S, Connection

pytestmark = pytest.mark.cluster


def _raw(url: str, head: bytes, body: bytes = b"", wait_s: float = 15) -> tuple[bytes, float]:
    """Send ``head`` + ``body`` on a fresh socket, then read the answer; (answer, seconds until its first byte)."""
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=wait_s) as s:
        t0 = time.perf_counter()
        s.sendall(head + body)
        first = s.recv(65536)
        took = time.perf_counter() - t0
        chunks = [first]
        while True:
            try:
                more = s.recv(65536)
            except (TimeoutError, ConnectionResetError):
                break
            if not more:
                break
            chunks.append(more)
    return b"".join(chunks), took


def _head(method: str, path: str, length: int, token: str | None = None, ctype: str = "application/json") -> bytes:
    lines = [f"{method} {path} HTTP/1.1", "Host: 127.0.0.1", f"Content-Type: {ctype}", f"Content-Length: {length}"]
    if token:
        lines.append(f"Authorization: Bearer {token}")
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def test_malformed_json_without_a_token_is_401_not_422(controller):
    conn = Connection(controller.url, token=None)
    try:
        status, data, headers = conn.request("POST", "/v1/jobs", b"{not json", {"Content-Type": "application/json"})
    finally:
        conn.close()
    assert status == 401 and b"bearer token" in data and headers.get("www-authenticate") == "Bearer"
    assert b"JSON" not in data


def test_an_unauthenticated_big_body_is_refused_before_it_is_sent(controller):
    """56 MB declared, 1 KB sent: the 401 comes back at once, without waiting for (or reading) the rest."""
    answer, took = _raw(controller.url, _head("POST", "/v1/objects?format=stl", 56 << 20, ctype="application/octet-stream"), b"x" * 1024)
    assert answer.startswith(b"HTTP/1.1 401"), answer[:200]
    assert b"connection: close" in answer.lower()
    print(f"\n401 for a 56 MB unauthenticated upload after {took * 1e3:.1f} ms")


def test_a_stalled_body_is_408_after_the_timeout(controller):
    answer, took = _raw(controller.url, _head("POST", "/v1/jobs", 1000, token=TOKEN), b"{abc}", wait_s=BODY_TIMEOUT_S + 20)
    assert answer.startswith(b"HTTP/1.1 408"), answer[:300]
    assert b"GRASPGRID_BODY_TIMEOUT_S" in answer
    assert BODY_TIMEOUT_S * 0.9 <= took < BODY_TIMEOUT_S + 15
    print(f"\n408 for a stalled authenticated body after {took:.2f} s (GRASPGRID_BODY_TIMEOUT_S = {BODY_TIMEOUT_S})")


def test_a_stalled_body_without_a_token_is_401_at_once(controller):
    answer, took = _raw(controller.url, _head("POST", "/v1/jobs", 1000), b"{abc}")
    assert answer.startswith(b"HTTP/1.1 401"), answer[:200]
    assert took < BODY_TIMEOUT_S  # answered from the headers, not after the body timeout


def test_health_answers_while_unauthenticated_clients_send_big_bodies(controller):
    import threading

    import httpx

    stop = threading.Event()
    refused = []

    def flood():
        while not stop.is_set():
            answer, _ = _raw(
                controller.url, _head("POST", "/v1/objects?format=stl", 56 << 20, ctype="application/octet-stream"), b"y" * 65536
            )
            refused.append(answer[:12])

    threads = [threading.Thread(target=flood, daemon=True) for _ in range(2)]
    for t in threads:
        t.start()
    try:
        with httpx.Client(timeout=10) as c:
            codes = [c.get(controller.url + "/healthz").status_code for _ in range(20)]
    finally:
        stop.set()
        for t in threads:
            t.join(30)
    assert codes == [200] * 20
    assert refused and all(a == b"HTTP/1.1 401" for a in refused)
