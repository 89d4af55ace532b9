"""Headless Chromium for tests, driven by selenium + chromedriver (Debian: chromium, chromium-driver).

``open_page(path)`` yields a selenium driver on a ``file://`` page with a fresh profile and no
network helpers; ``browser_errors(driver)`` returns the page's SEVERE console entries. Tests skip
with a clear message where Chromium or chromedriver is not installed (``.ci/run`` installs them).
Screenshots go to ``$JUGGLERL_TEST_ARTIFACTS`` (default ``test-artifacts/`` in the repository).
"""

from __future__ import annotations

import base64
import io
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader", "--window-size=1100,760")
"""Software WebGL (SwiftShader) on a headless machine: the pages under test are our own local files."""

ARTIFACTS = Path(os.environ.get("JUGGLERL_TEST_ARTIFACTS", Path(__file__).resolve().parents[1] / "test-artifacts"))


def _binaries() -> tuple[str, str]:
    chrome = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")) if p), None)
    driver = shutil.which("chromedriver")
    if chrome is None or driver is None:
        pytest.skip("headless browser check skipped: chromium and chromedriver are not installed "
                    "(Debian: apt-get install -y chromium chromium-driver; .ci/run does this)")
    return chrome, driver


@contextmanager
def open_page(path: Path, query: str = "") -> Iterator[object]:
    """A selenium Chrome driver that has loaded ``path`` (an HTML file)."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install selenium)")
    from selenium.webdriver.chrome.service import Service

    chrome, driver_bin = _binaries()
    profile = tempfile.mkdtemp(prefix="jugglerl-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(executable_path=driver_bin))
    try:
        driver.set_page_load_timeout(60)
        driver.get(Path(path).resolve().as_uri() + query)
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def wait_for(driver, js: str, timeout: float = 30.0):
    """Poll ``return <js>`` until it is truthy; returns its value."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        value = driver.execute_script(f"return {js};")
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for: {js}")


def browser_errors(driver) -> list[str]:
    """SEVERE console messages (uncaught errors, console.error, failed loads) since the last call."""
    return [e["message"] for e in driver.get_log("browser") if e.get("level") == "SEVERE"]


def canvas_pixels(driver, selector: str = "canvas") -> np.ndarray:
    """(H, W, 3) uint8 pixels of a canvas (WebGL canvases need preserveDrawingBuffer)."""
    from PIL import Image

    url = driver.execute_script(f"return document.querySelector({selector!r}).toDataURL('image/png');")
    raw = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(raw)).convert("RGB"))


def not_blank(pixels: np.ndarray) -> bool:
    """More than one colour in clear amounts: at least 2 % of the pixels differ from the most common one."""
    flat = pixels.reshape(-1, pixels.shape[-1])
    _, counts = np.unique(flat, axis=0, return_counts=True)
    return flat.shape[0] > 0 and 1.0 - counts.max() / flat.shape[0] > 0.02


def save_screenshot(driver, name: str) -> Path:
    """Keep a screenshot of the page as a test artefact; returns its path."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    driver.save_screenshot(str(path))
    return path
