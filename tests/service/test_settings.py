"""Settings fail fast and read GRASPGRID_* variables."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from service.settings import Settings


def test_token_required_unless_dev_mode(monkeypatch):
    for k in ("GRASPGRID_TOKEN", "GRASPGRID_DEV_MODE"):
        monkeypatch.delenv(k, raising=False)
    with pytest.raises(ValidationError, match="GRASPGRID_TOKEN"):
        Settings()
    monkeypatch.setenv("GRASPGRID_DEV_MODE", "1")
    assert Settings().token is None
    monkeypatch.setenv("GRASPGRID_TOKEN", "0123456789abcdef")
    s = Settings()
    assert s.token.get_secret_value() == "0123456789abcdef" and "0123456789abcdef" not in repr(s)


def test_env_prefix_and_bounds(monkeypatch):
    monkeypatch.setenv("GRASPGRID_TOKEN", "0123456789abcdef")
    monkeypatch.setenv("GRASPGRID_MAX_BODY_BYTES", "4096")
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.2:6379")
    s = Settings()
    assert s.max_body_bytes == 4096 and s.ray_address == "127.0.0.2:6379"
    monkeypatch.setenv("GRASPGRID_MAX_BODY_BYTES", "1")
    with pytest.raises(ValidationError):
        Settings()
