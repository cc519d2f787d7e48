"""HTTP helpers: a response's status raised as the :mod:`~graspgrid.client.errors` exception for it (FastAPI's
``detail`` made one line), and request bodies (bytes, or a file's bytes)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx

from graspgrid.client.errors import BY_STATUS, ApiError, ServerError


def reason_of(detail: Any) -> str:
    """FastAPI's detail as one line: a string as is; validation errors as 'loc: msg; ...'."""
    if isinstance(detail, str):
        return detail
    if isinstance(detail, list):
        parts = []
        for e in detail:
            if isinstance(e, dict):
                loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body")
                parts.append(f"{loc}: {e.get('msg', '')}" if loc else str(e.get("msg", "")))
            else:
                parts.append(str(e))
        return "; ".join(parts)
    return json.dumps(detail) if detail is not None else ""


def raise_for_status(r: httpx.Response) -> httpx.Response:
    """``r`` if 2xx, else the :class:`ApiError` subclass of its status."""
    if r.is_success:
        return r
    try:
        body = r.json()
        detail = body.get("detail", body) if isinstance(body, dict) else body
    except ValueError:
        body = detail = r.text
    cls = BY_STATUS.get(r.status_code, ServerError if r.status_code >= 500 else ApiError)
    raise cls(r.status_code, reason_of(detail) or r.reason_phrase, detail, r.headers, body)


def read_body(data: bytes | str | Path) -> bytes:
    """Bytes as given; a path (``Path``, or ``str``) read from disk."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    return Path(data).read_bytes()


def drop_none(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}
