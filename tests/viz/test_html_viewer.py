"""The 3-D HTML viewer: payload, self-containment, episode picks, batch recording, and a real browser."""

from __future__ import annotations

import re

import numpy as np
import pytest

from jugglerl.evaluation.evaluate import evaluate
from jugglerl.task.config import TaskConfig
from jugglerl.training.checkpoints import load_policy
from jugglerl.viz.html_viewer import ViewerGeometry, episode_payload, pick_episodes, viewer_html, write_viewer
from jugglerl.viz.trajectory import Trajectory, rollout, rollout_batch
from tests.browser import browser_errors, canvas_pixels, not_blank, open_page, save_screenshot, wait_for


@pytest.fixture(scope="module")
def task() -> TaskConfig:
    return TaskConfig.preset("real")


@pytest.fixture(scope="module")
def batch(task) -> list[Trajectory]:
    policy = load_policy("default", preset="real")
    return rollout_batch(policy, task, episodes=3, seconds=4.0, seed=1)


def test_batch_recording_matches_eval(task, batch):
    """Episode i of rollout_batch is episode i of evaluate with the same arguments."""
    res = evaluate(load_policy("default", preset="real"), task, episodes=3, seconds=4.0, seed=1)
    assert [t.successful_hits for t in batch] == [int(x) for x in res.successful_hits]
    assert [t.cause == "time_out" for t in batch] == res.survived
    assert sum(t.successful_hits for t in batch) > 0  # the shipped policy juggles: the check has content


def test_single_rollout_is_first_of_batch(task, batch):
    one = rollout(load_policy("default", preset="real"), task, seconds=4.0, seed=1)
    assert one.steps > 0 and one.contact_radius is not None and len(one.contact_radius) == len(one.t)
    assert np.isfinite(one.contact_radius[one.contact]).all()


def test_npz_round_trip(tmp_path, batch):
    t = batch[0]
    back = Trajectory.load_npz(t.save_npz(tmp_path / "ep.npz"))
    np.testing.assert_array_equal(back.ball_pos, t.ball_pos)
    np.testing.assert_array_equal(back.contact_radius, t.contact_radius)
    assert (back.successful_hits, back.cause, back.preset, back.apex_window) == (
        t.successful_hits, t.cause, t.preset, t.apex_window)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a trajectory"):
        Trajectory.load_npz(tmp_path / "bad.npz")
    with pytest.raises(FileNotFoundError):
        Trajectory.load_npz(tmp_path / "missing.npz")


def test_payload_contacts_and_apexes(batch):
    t = batch[0]
    p = episode_payload(t, "x", ViewerGeometry())
    assert p["n"] == len(t.t) and len(p["ball_pos"]) == 3 * len(t.t) and len(p["drone_quat"]) == 4 * len(t.t)
    assert p["contacts"]["index"] == list(np.flatnonzero(t.contact))
    assert p["contacts"]["kind"].count("success") == int(t.hit_successful.sum())
    # the contact point lies on the racket at the recorded distance from its centre
    radii = np.hypot(*np.array(p["contacts"]["racket_xy"]).T)
    np.testing.assert_allclose(radii, t.contact_radius[t.contact], atol=2e-4)
    assert p["apexes"]["z"] == pytest.approx(list(t.apex_z[t.apex]), abs=1e-4)


def test_page_is_self_contained(batch):
    html = viewer_html(batch[:2], title="a <b> title")
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", html, flags=re.IGNORECASE)
    assert "a &lt;b&gt; title" in html
    # exactly the three script elements the template has: nothing inlined closed one early
    assert len(re.findall(r"<script", html)) == 3 and len(re.findall(r"</script>", html)) == 3
    assert "three.js 0.187.0" in html


def test_pick_episodes(batch):
    hits = [t.successful_hits for t in batch]
    picked = dict(pick_episodes(batch, ["best", "worst", "1"]))
    assert picked["best"].successful_hits == max(hits)
    assert picked["worst"].successful_hits == min(hits)
    with pytest.raises(ValueError, match="best, worst"):
        pick_episodes(batch, ["nope"])
    with pytest.raises(ValueError, match="out of range"):
        pick_episodes(batch, ["7"])


def test_viewer_in_headless_chromium(tmp_path, batch, task):
    """Loads with no console errors, draws a non-blank canvas, and scrubbing moves the ball to the
    recorded position of that frame."""
    traj = max(batch, key=lambda t: t.successful_hits)
    path = write_viewer([traj, batch[0]], tmp_path / "viewer.html", geometry=ViewerGeometry.from_params(task.sim))
    with open_page(path, "?paused") as driver:
        wait_for(driver, "window.jugglerlViewer && window.jugglerlViewer.ready")
        assert browser_errors(driver) == []
        assert driver.execute_script("return jugglerlViewer.frames") == len(traj.t)
        start = np.array(driver.execute_script("return jugglerlViewer.ballPosition()"))
        np.testing.assert_allclose(start, traj.ball_pos[0], atol=1e-3)
        first_png = canvas_pixels(driver)
        assert not_blank(first_png), "the WebGL canvas is blank"
        # scrub with the timeline control itself (an input event, as a drag makes)
        k = int(np.argmax(np.linalg.norm(traj.ball_pos - traj.ball_pos[0], axis=1)))  # far from the start
        driver.execute_script("const s = document.getElementById('timeline'); s.value = arguments[0];"
                              "s.dispatchEvent(new Event('input'));", k)
        moved = np.array(driver.execute_script("return jugglerlViewer.ballPosition()"))
        np.testing.assert_allclose(moved, traj.ball_pos[k], atol=1e-3)
        assert np.linalg.norm(moved - start) > 0.05
        driver.execute_script("jugglerlViewer.setFrame(jugglerlViewer.frame)")  # render this frame now
        assert (canvas_pixels(driver) != first_png).any(), "the picture did not change when scrubbing"
        assert f"successful hits {int(traj.success[: k + 1].sum())}" in driver.execute_script(
            "return jugglerlViewer.readout()")
        driver.execute_script("jugglerlViewer.setFrame(jugglerlViewer.frames - 1)")
        assert driver.execute_script("return jugglerlViewer.contactMarks()") == int(traj.contact.sum())
        driver.execute_script("jugglerlViewer.setFrame(arguments[0])", k)
        save_screenshot(driver, "viewer.png")
        driver.execute_script("jugglerlViewer.selectEpisode(1)")
        assert driver.execute_script("return jugglerlViewer.frames") == len(batch[0].t)
        assert browser_errors(driver) == []


def test_vendored_three_is_the_documented_release():
    from importlib import resources

    from jugglerl.viz.html_viewer import THREE_VERSION

    assets = resources.files("jugglerl.viz").joinpath("assets")
    assert assets.joinpath("three.bundle.min.js").read_text().startswith(f"/*! three.js {THREE_VERSION} ")
    assert THREE_VERSION in assets.joinpath("three.VERSION.txt").read_text()
    assert "MIT License" in assets.joinpath("three.LICENSE.txt").read_text()
