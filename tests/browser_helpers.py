"""Test helpers: a real headless Chromium driven by Playwright, and pixel statistics of screenshots.

The browser is the system's Chromium (Debian's ``chromium`` package, ``make ui-deps``), never one
Playwright downloads. Tests skip with the reason when no Chromium binary (or no Playwright) is found.
WebGL runs on SwiftShader (software), so 3D views render on machines without a GPU.
"""

from __future__ import annotations

import io
import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import pytest

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


def chromium_path() -> str | None:
    """The Chromium binary: ``$GRASPGRID_CHROMIUM``, else the first of :data:`CANDIDATES` on PATH."""
    env = os.environ.get("GRASPGRID_CHROMIUM")
    if env:
        return env if os.access(env, os.X_OK) else None
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


def require_chromium() -> str:
    """The Chromium path, or skip the test saying what is missing."""
    path = chromium_path()
    if path is None:
        pytest.skip(
            "no Chromium binary found (apt-get install -y chromium, or `make ui-deps`; "
            "or set GRASPGRID_CHROMIUM): the browser tests need a real browser"
        )
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e '.[test]')")
    return path


@contextmanager
def launched_browser():
    """A headless Chromium (Playwright ``Browser``), closed on exit."""
    from playwright.sync_api import sync_playwright

    path = require_chromium()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=path, headless=True, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def image_stats(png: bytes, background: tuple[int, int, int] = (0xF4, 0xF6, 0xF8)) -> dict:
    """Pixel statistics of a PNG: distinct colours, share of pixels away from ``background``, per-colour shares."""
    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3).astype(int)
    far = np.abs(a - np.asarray(background)).max(axis=1) > 24
    colours, counts = np.unique(a // 8, axis=0, return_counts=True)  # 5-bit bins: ignore antialiasing noise
    return {
        "pixels": len(a),
        "distinct": int((counts > 20).sum()),
        "foreground": float(far.mean()),
        "colours": colours,
        "counts": counts,
        "array": a,
    }


def share_near(stats: dict, rgb: str, tol: int = 40) -> float:
    """Share of pixels within ``tol`` (per channel) of colour ``#rrggbb``."""
    import numpy as np

    want = np.array([int(rgb[i : i + 2], 16) for i in (1, 3, 5)])
    return float((np.abs(stats["array"] - want).max(axis=1) <= tol).mean())


def screenshot_dir(tmp_path: Path) -> Path:
    """Where tests put screenshots: ``$GRASPGRID_SCREENSHOTS`` (e.g. docs/screenshots) or the test's tmp dir."""
    d = Path(os.environ.get("GRASPGRID_SCREENSHOTS") or tmp_path)
    d.mkdir(parents=True, exist_ok=True)
    return d
