"""The interactive ``make demo`` in Debian's Chromium: the demo sign-in and the pages on the live pipeline.

Runs ``python -m campus_tools.demo --port P --max-frames N`` (the whole suite on the embedded default,
the PETS09 clip in real time), signs in through the demo's local provider (auth code + PKCE, "sign in as
demo admin"), and checks the cameras page (both virtual cameras online, applied revisions), the drawing
editor (a privacy-blurred snapshot of the east view with its zone, line and calibration), and the campus
map (both zones, with the occupancy the demo's tracker publishes, people as dots with global ids, and a flow
arrow between the views once re-identification matched a walk). Screenshots go to docs/screenshots/.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from campus_shared.paths import REPO_ROOT, default_data_dir
from playwright.sync_api import Browser, Page, ViewportSize

from tests.support.browser import SCREENSHOTS, chromium
from tests.support.eventually import eventually
from tests.support.ready import http_ok
from tests.support.servers import free_port

pytestmark = [pytest.mark.browser, pytest.mark.e2e]

DESKTOP: ViewportSize = {"width": 1280, "height": 800}
#: Frames the demo plays (at the clip's 7 fps) before it only serves the web app.
DEMO_FRAMES = 420
START_TIMEOUT_S = 90.0
WAIT_MS = 60_000


@dataclass(frozen=True, slots=True)
class Demo:
    """A running ``campus_tools.demo`` and where its web app and logs are."""

    proc: subprocess.Popen[bytes]
    base: str
    out_log: Path
    err_log: Path

    def running(self) -> None:
        """Fail the test (with the demo's log) if the demo has ended."""
        if self.proc.poll() is not None:
            pytest.fail(f"the demo ended ({self.proc.returncode}):\n{self.err_log.read_text()[-3000:]}")


@contextmanager
def _demo(tmp_path: Path, max_frames: int) -> Iterator[Demo]:
    """Start the interactive demo on a free port and wait for its web app; stop it (SIGINT, then kill)."""
    if not (default_data_dir() / "pets09_s2l1" / "vtest.avi").is_file():
        pytest.fail(f"PETS09 clip not found under {default_data_dir()}")
    port = free_port()
    out_log, err_log = tmp_path / "demo.out", tmp_path / "demo.err"
    args = [sys.executable, "-m", "campus_tools.demo", "--port", str(port), "--max-frames", str(max_frames)]
    with out_log.open("wb") as out, err_log.open("wb") as err:
        proc = subprocess.Popen(args, stdout=out, stderr=err, cwd=REPO_ROOT, env=dict(os.environ))
    demo = Demo(proc, f"http://127.0.0.1:{port}", out_log, err_log)
    try:
        http_ok(
            f"{demo.base}/healthz",
            timeout_s=START_TIMEOUT_S,
            alive=demo.running,
            what="the demo serves /healthz",
        )
        yield demo
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _signed_in(browser: Browser, base: str, errors: list[str], signin_shot: str | None = None) -> Page:
    """A page signed in as the demo admin (auth code + PKCE at the demo's provider); page errors go to
    ``errors``; ``signin_shot`` names a screenshot of the provider's sign-in page."""
    page = browser.new_page(viewport=DESKTOP)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.set_default_timeout(WAIT_MS)
    page.goto(f"{base}/")
    page.click("#sign-in")
    page.locator("#demo-admin").wait_for()
    if signin_shot is not None:
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / signin_shot))
    page.click("#demo-admin")
    page.locator("#who").get_by_text("demo-admin").wait_for()
    return page


@pytest.mark.timeout(400)
def test_demo_sign_in_and_pages(tmp_path: Path) -> None:
    with _demo(tmp_path, DEMO_FRAMES) as demo, chromium() as browser:
        base = demo.base
        errors: list[str] = []
        page = _signed_in(browser, base, errors, signin_shot="demo-signin.png")
        for cam in ("west", "east"):
            row = page.locator(f'#cameras tr[data-camera="{cam}"]')
            row.locator('[data-status="online"]').wait_for()
            row.locator("td.rev-applied").get_by_text("1 / 1", exact=True).wait_for()
        page.screenshot(path=str(SCREENSHOTS / "demo-cameras.png"), full_page=True)

        page.goto(f"{base}/#/cameras/east/draw")
        page.locator('#snapshot[src^="blob:"]').wait_for()
        page.locator("#reprojection").wait_for()
        assert "Reprojection error" in page.locator("#reprojection").inner_text()
        page.screenshot(path=str(SCREENSHOTS / "demo-editor.png"), full_page=True)

        page.goto(f"{base}/#/map")
        for zone in ("west/west_path", "east/junction"):
            page.locator(f'circle.bubble[data-zone="{zone}"]').wait_for()
        # the people the demo's trackers follow, as dots labelled with their global ids, and the
        # walks re-identification matched between the two views as a flow arrow
        page.locator("circle.person").first.wait_for()
        page.locator("line.flow").first.wait_for()
        flow = page.locator("line.flow").first
        assert {flow.get_attribute("data-from"), flow.get_attribute("data-to")} == {"west", "east"}
        page.wait_for_timeout(2500)  # one more poll of the live occupancy
        page.screenshot(path=str(SCREENSHOTS / "demo-map.png"), full_page=True)
        assert not errors, errors


#: Frames per pass of the clip in the looping test (about 3 s at the clip's 7 fps).
LOOP_FRAMES = 20
#: Passes the clip plays through before the editor is checked.
LOOP_PASSES = 2


def _restarts(log: Path) -> dict[str, int]:
    """Detector runs after the first that each camera's tracker saw (its log line per restart)."""
    counts: dict[str, int] = {}
    for cam in re.findall(r"(\w+): the detector restarted", log.read_text(errors="replace")):
        counts[cam] = counts.get(cam, 0) + 1
    return counts


@pytest.mark.timeout(400)
def test_demo_keeps_snapshots_and_live_apply_after_the_clip_played_twice(tmp_path: Path) -> None:
    """The interactive demo loops its clip: after two passes the editor still gets a snapshot, a saved
    change is applied by the running detector and tracker, and SIGTERM ends it with the summary."""
    with _demo(tmp_path, LOOP_FRAMES) as demo:
        base = demo.base

        def played_twice() -> None:
            demo.running()
            counts = _restarts(demo.err_log)
            assert all(counts.get(cam, 0) >= LOOP_PASSES for cam in ("west", "east")), counts

        eventually(played_twice, what=f"the clip played {LOOP_PASSES + 1} times", timeout_s=START_TIMEOUT_S)
        assert "CampusTrack demo ready: web app on" in demo.out_log.read_text()
        with chromium() as browser:
            errors: list[str] = []
            page = _signed_in(browser, base, errors)
            row = page.locator('#cameras tr[data-camera="east"]')
            row.locator('[data-status="online"]').wait_for()

            page.goto(f"{base}/#/cameras/east/draw")
            page.locator('#snapshot[src^="blob:"]').wait_for()
            corner = page.locator('.handle[data-kind="zones"][data-index="0"][data-k="0"]')
            corner.focus()
            page.keyboard.press("ArrowRight")
            page.click("#save-drawing")
            page.locator("#revision").get_by_text("revision 2").wait_for()

            page.goto(f"{base}/#/cameras")
            applied = page.locator('#cameras tr[data-camera="east"] td.rev-applied')
            applied.get_by_text("2 / 2", exact=True).wait_for()
            assert not errors, errors
        demo.proc.send_signal(signal.SIGTERM)
        assert demo.proc.wait(timeout=60) == 0, demo.err_log.read_text()[-3000:]
    text = demo.out_log.read_text()
    assert "CampusTrack demo summary" in text
    summary = json.loads(text.strip().splitlines()[-1])
    assert summary["cameras"]["east"]["frames"] > LOOP_FRAMES * LOOP_PASSES, summary["cameras"]
    assert "global_ids" in summary["legend"]
