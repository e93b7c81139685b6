"""Headless Chromium for the viewer tests and the README screenshot (Debian's, never a download).

`chromium()` yields a Playwright browser driving /usr/bin/chromium (or $BLF_CHROMIUM);
`skip_reason()` says why the browser tests cannot run here (None when they can).
Pixel helpers count the pixels that differ from the viewer's solid white background.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
from collections.abc import Iterator

import numpy as np

CHROMIUM = os.environ.get("BLF_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # WebGL on the CPU (no GPU in CI)
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--disable-dev-shm-usage",
]
VIEWPORT = {"width": 800, "height": 600}
HIDE_GUI = ".dg { display: none !important; }"  # meshcat's dat.GUI panel, top right


def skip_reason() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install -e .[test])"
    if not os.path.exists(CHROMIUM):
        return f"no Chromium at {CHROMIUM} (apt-get install chromium, or set BLF_CHROMIUM)"
    return None


@contextlib.contextmanager
def chromium() -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS, headless=True)
        try:
            yield browser
        finally:
            browser.close()


def pixels(png: bytes) -> np.ndarray:
    """RGB array (h x w x 3, uint8) of a PNG screenshot."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def foreground(png: bytes, background: tuple[int, int, int] = (255, 255, 255), tol: int = 12) -> int:
    """Number of pixels farther than `tol` (any channel) from the background colour."""
    img = pixels(png).astype(int)
    return int(np.count_nonzero(np.abs(img - np.array(background)).max(axis=2) > tol))


def changed(a: bytes, b: bytes, tol: int = 12) -> int:
    """Number of pixels that differ by more than `tol` between two same-size screenshots."""
    return int(np.count_nonzero(np.abs(pixels(a).astype(int) - pixels(b).astype(int)).max(axis=2) > tol))
