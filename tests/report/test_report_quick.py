"""`jugglerl report --quick` end to end (the CI run of the report) and its page in headless Chromium."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jugglerl.cli import main
from tests.browser import browser_errors, not_blank, open_page, save_screenshot, wait_for

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["report", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


def test_quick_report_has_every_experiment(report, capsys):
    data = json.loads((report / "report.json").read_text())
    assert list(data)[:3] == ["eval", "replays", "heights"]
    for name, r in data.items():
        assert "error" not in r, f"{name}: {r.get('error')}"
        if "missing" in r:
            continue
        assert r["command"].startswith("jugglerl "), name
        assert r.get("tables") or r.get("figures") or r.get("viewer") or r.get("markdown"), name
    for name in ("eval", "heights", "restitution", "bench", "deploy", "sysid", "curves", "twin-real-world"):
        assert "missing" not in data[name], name
        tables = data[name].get("tables", [])
        assert all("paper" in t["columns"][-1] for t in tables), name
        assert tables or "paper" in data[name]["markdown"], name
    md = (report / "report.md").read_text()
    assert "## RL vs MBPP across release heights" in md and "(assets/heights-heights.png)" in md
    # a second run reuses every cached result and writes the same numbers
    capsys.readouterr()
    assert main(["report", "--quick", "--out", str(report), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert printed.count("cached") == sum("missing" not in r for r in data.values())
    assert json.loads((report / "report.json").read_text())["eval"]["tables"] == data["eval"]["tables"]


def test_report_page_in_headless_chromium(report):
    """Every image loads, no console errors, the embedded 3-D viewer renders."""
    with open_page(report / "report.html") as driver:
        wait_for(driver, "document.readyState === 'complete'")
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.alt, i.complete && i.naturalWidth > 0])")
        assert len(images) >= 2 and all(ok for _, ok in images), images
        frame = driver.find_element("css selector", "iframe.viewer")
        driver.execute_script("arguments[0].scrollIntoView()", frame)
        driver.switch_to.frame(frame)
        wait_for(driver, "window.jugglerlViewer && window.jugglerlViewer.ready")
        from tests.browser import canvas_pixels

        assert not_blank(canvas_pixels(driver)), "the embedded viewer's canvas is blank"
        n = driver.execute_script("return jugglerlViewer.frames")
        a = np.array(driver.execute_script("jugglerlViewer.setFrame(0); return jugglerlViewer.ballPosition()"))
        b = np.array(driver.execute_script(f"jugglerlViewer.setFrame({n - 1}); return jugglerlViewer.ballPosition()"))
        assert np.linalg.norm(a - b) > 0.01
        driver.switch_to.default_content()
        save_screenshot(driver, "report.png")
        assert browser_errors(driver) == []
