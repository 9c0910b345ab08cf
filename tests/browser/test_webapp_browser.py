"""The admin web app in Debian's Chromium (Playwright), against real servers and service processes.

Mosquitto, Redis and the OIDC provider come from the session fixtures; the config API (with the web app),
a detector (PETS09 clip, real time, for the privacy-blurred snapshot) and a tracker run as processes. The
test signs in through the provider's login form (auth code + PKCE), checks a field error from the API's
problem details, draws a zone by clicking on the snapshot, saves it and waits until the running tracker
and detector report the new revision; then the map shows the occupancy the running tracker publishes for
the new zone and the people the running tracker follows, as dots with their global ids. For the crowd
alerts the test then publishes a retained ``OccupancyMessage`` over capacity and a ``crowding`` event, as
the tracker does when a zone is crowded (the clip may not crowd the zone in the test's few seconds), and
for today's flows a matched ``IdentityMessage`` as re-identification does (no reid service runs here).
Screenshots of every page go to docs/screenshots/.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from campus_shared.codec import encode
from campus_shared.paths import REPO_ROOT, default_data_dir
from campus_shared.schemas.v1 import EventMessage, IdentityMessage, OccupancyMessage, ZoneOccupancy
from campus_shared.topics import TopicTree
from paho.mqtt import publish
from playwright.sync_api import ViewportSize

from tests.support.browser import SCREENSHOTS, chromium, stop
from tests.support.eventually import eventually
from tests.support.ready import http_ok
from tests.support.servers import Mosquitto, OidcProvider, free_port

pytestmark = [pytest.mark.browser, pytest.mark.integration]

DESKTOP: ViewportSize = {"width": 1280, "height": 800}
PHONE: ViewportSize = {"width": 390, "height": 844}
ADMIN_CLIENT = ("campus-admin", "campus-admin-secret")
USER, PASSWORD = "admin", "admin-password"
START_TIMEOUT_S = 60.0
WAIT_MS = 45_000
#: Click positions of the zone's corners, as fractions of the snapshot's width and height.
ZONE_CLICKS = ((0.30, 0.45), (0.70, 0.45), (0.75, 0.80), (0.25, 0.80))
ZONE_NAME = "plaza"
ZONE_CAPACITY = 3
ZONE_MIN_INSIDE_S = 0.5  # the zone hysteresis, set in the zone's properties
PEOPLE_IN_ZONE = 4
#: cam2 runs no tracker: the test publishes its occupancy (a crowded zone) itself.
CAM2_OFFSET_M = 36.0
CAM2_ZONE: dict[str, Any] = {
    "name": "lawn",
    "polygon": [[0.2, 0.4], [0.8, 0.4], [0.8, 0.9], [0.2, 0.9]],
    "capacity": 2,
}
#: A second cam2 zone whose crowd alert comes as a ``crowding`` event (nothing else touches it).
CAM2_ALERT_ZONE: dict[str, Any] = {
    "name": "steps",
    "polygon": [[0.2, 0.05], [0.8, 0.05], [0.8, 0.3], [0.2, 0.3]],
    "capacity": 5,
}
PEOPLE_ON_STEPS = 8


def _clip() -> Path:
    clip = default_data_dir() / "pets09_s2l1" / "vtest.avi"
    if not clip.is_file():
        pytest.fail(f"PETS09 clip not found at {clip}")
    return clip


def _camera(camera_id: str, clip: Path, offset_m: float, zones: list[dict[str, Any]]) -> dict[str, Any]:
    """A camera with a line ``gate``, ``zones`` and a map calibration ``offset_m`` metres east."""
    return {
        "camera_id": camera_id,
        "name": f"Browser test {camera_id}",
        "area": "test plaza",
        "source": f"{clip.parent.name}/{clip.name}",  # under the media folder; the box's setting opens it
        "frame_size_px": [768, 576],
        "snapshot_allowed": True,
        "lines": [{"name": "gate", "start": [0.5, 0.1], "end": [0.5, 0.9]}],
        "zones": zones,
        "map_calibration": {
            "method": "homography",
            "pairs": [
                {"image": [0.0, 0.0], "map_m": [offset_m, 0.0]},
                {"image": [1.0, 0.0], "map_m": [offset_m + 30.0, 0.0]},
                {"image": [1.0, 1.0], "map_m": [offset_m + 30.0, 20.0]},
                {"image": [0.0, 1.0], "map_m": [offset_m, 20.0]},
            ],
        },
    }


@contextlib.contextmanager
def _process(args: list[str], env: dict[str, str], log: Path) -> Iterator[subprocess.Popen[bytes]]:
    with log.open("wb") as out:
        proc = subprocess.Popen(
            args, env={**os.environ, **env}, stdout=out, stderr=subprocess.STDOUT, cwd=REPO_ROOT
        )
        try:
            yield proc
        finally:
            stop(proc)


def _wait_http(url: str, proc: subprocess.Popen[bytes], log: Path) -> None:
    def running() -> None:
        if proc.poll() is not None:
            pytest.fail(f"{url}: the process ended ({proc.returncode}):\n{log.read_text()[-3000:]}")

    http_ok(url, timeout_s=START_TIMEOUT_S, alive=running)


def _shot(page: Any, name: str) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / name), full_page=True)


@pytest.mark.timeout(400)
def test_admin_app_end_to_end(
    tmp_path: Path, mosquitto: Mosquitto, oidc: OidcProvider, redis_db_url: str, topic_prefix: str
) -> None:
    clip = _clip()
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    mqtt = {"MQTT__PORT": str(mosquitto.port), "MQTT__TOPIC_ROOT": topic_prefix, "HEARTBEAT_S": "1"}
    api_env = {f"CAMPUS_CONFIG_API_{k}": v for k, v in mqtt.items()} | {
        "CAMPUS_CONFIG_API_INSTANCE": "browser",
        "CAMPUS_CONFIG_API_HTTP_PORT": str(port),
        "CAMPUS_CONFIG_API_DATABASE_URL": f"sqlite+aiosqlite:///{tmp_path / 'config.db'}",
        "CAMPUS_CONFIG_API_REDIS_URL": redis_db_url,
        "CAMPUS_CONFIG_API_OIDC__ISSUER": oidc.issuer,
    }
    det_env = {f"CAMPUS_DETECTOR_{k}": v for k, v in mqtt.items()} | {
        "CAMPUS_DETECTOR_INSTANCE": "browser",
        "CAMPUS_DETECTOR_CAMERA_ID": "cam1",
        "CAMPUS_DETECTOR_SOURCE": str(clip),
        "CAMPUS_DETECTOR_REALTIME": "true",
        "CAMPUS_DETECTOR_SOURCE_FPS": "7",
        "CAMPUS_DETECTOR_INTRA_OP_THREADS": "1",
    }
    trk_env = {f"CAMPUS_TRACKER_{k}": v for k, v in mqtt.items()} | {
        "CAMPUS_TRACKER_INSTANCE": "browser",
        "CAMPUS_TRACKER_CAMERAS": "cam1",
    }
    py = sys.executable
    with contextlib.ExitStack() as stack:
        api = stack.enter_context(
            _process([py, "-m", "tests.browser.serve_api"], api_env, tmp_path / "api.log")
        )
        _wait_http(f"{base}/healthz", api, tmp_path / "api.log")
        token = oidc.token(*ADMIN_CLIENT)
        client = stack.enter_context(
            httpx.Client(base_url=f"{base}/api/v1", headers={"Authorization": f"Bearer {token}"}, timeout=10)
        )
        assert client.post("/cameras", json=_camera("cam1", clip, 0.0, [])).status_code == 201
        cam2 = _camera("cam2", clip, CAM2_OFFSET_M, [CAM2_ZONE, CAM2_ALERT_ZONE])
        assert client.post("/cameras", json=cam2).status_code == 201
        r = client.post(
            "/associations",
            json={"a": {"camera_id": "cam1", "line": "gate"}, "b": {"camera_id": "cam2", "line": "gate"}},
        )
        assert r.status_code == 201, r.text
        head = client.get("/cameras/cam1").json()["revision"]
        stack.enter_context(_process([py, "-m", "campus_tracker"], trk_env, tmp_path / "tracker.log"))
        stack.enter_context(_process([py, "-m", "campus_detector"], det_env, tmp_path / "detector.log"))

        browser = stack.enter_context(chromium())
        page = browser.new_page(viewport=DESKTOP)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.set_default_timeout(WAIT_MS)

        # -- sign in through the provider (auth code + PKCE) ------------------------------------------
        page.goto(f"{base}/")
        page.locator("#sign-in").wait_for()
        _shot(page, "signin.png")
        page.click("#sign-in")
        page.fill("#username", USER)
        page.fill("#password", PASSWORD)
        page.click("#kc-login")
        page.locator("#who").get_by_text(USER).wait_for()
        assert "admin" in page.locator("#who").inner_text()

        # -- cameras with live status ------------------------------------------------------------------
        row = page.locator('#cameras tr[data-camera="cam1"]')
        row.locator('[data-status="online"]').wait_for()
        page.locator("#services tr", has_text="detector").locator(".pill.ok").wait_for()
        page.click("#refresh-all")
        page.locator("#refresh-note").get_by_text("Pinged").wait_for()
        _shot(page, "cameras.png")

        # -- settings form: an invalid value is refused, with the error at its field --------------------
        page.goto(f"{base}/#/cameras/cam1/settings")
        page.fill("#f-detector-conf-thres", "1.5")
        page.click("#save")
        field = page.locator('[data-field="detector.conf_thres"]')
        field.locator(".field-error").get_by_text("less than or equal to 1").wait_for()
        assert page.locator("#f-detector-conf-thres").get_attribute("aria-invalid") == "true"
        _shot(page, "settings-errors.png")
        assert client.get("/cameras/cam1").json()["revision"] == head, "an invalid form must not save"

        # -- drawing editor: a zone clicked on the privacy-blurred snapshot ------------------------------
        page.goto(f"{base}/#/cameras/cam1/draw")
        for _ in range(3):
            with contextlib.suppress(Exception):
                page.locator('#snapshot[src^="blob:"]').wait_for(timeout=15_000)
                break
            page.click("#new-snapshot")
        page.locator('#snapshot[src^="blob:"]').wait_for()
        assert "people blurred" in page.locator("#snapshot-note").inner_text()
        page.click('[data-tool="zones"]')
        box = page.locator("#overlay").bounding_box()
        assert box is not None
        for fx, fy in ZONE_CLICKS:
            page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        page.click("#finish")
        # keyboard: Tab to a corner, an arrow moves it (0.005 of the frame: within the check below)
        corner = page.locator('.handle[data-kind="zones"][data-index="0"][data-k="0"]')
        before = corner.get_attribute("aria-label")
        corner.focus()
        page.keyboard.press("ArrowRight")
        page.locator('.handle[data-kind="zones"][data-index="0"][data-k="0"]').wait_for()
        assert (
            page.locator('.handle[data-kind="zones"][data-index="0"][data-k="0"]').get_attribute("aria-label")
            != before
        )
        page.fill("#prop-name", ZONE_NAME)
        page.get_by_label("Capacity (people, empty: none)").fill(str(ZONE_CAPACITY))
        page.get_by_label("Seconds inside / outside before it counts").fill(str(ZONE_MIN_INSIDE_S))
        page.click("#save-drawing")
        page.locator("#revision").get_by_text(f"revision {head + 1}").wait_for()
        _shot(page, "editor.png")
        saved = client.get("/cameras/cam1/config").json()
        zone = next(z for z in saved["zones"] if z["name"] == ZONE_NAME)
        assert len(zone["polygon"]) == len(ZONE_CLICKS)
        assert zone["capacity"] == ZONE_CAPACITY
        assert zone["min_inside_s"] == ZONE_MIN_INSIDE_S
        for (x, y), (fx, fy) in zip(zone["polygon"], ZONE_CLICKS, strict=True):
            assert abs(x - fx) < 0.01
            assert abs(y - fy) < 0.01

        # -- the running tracker (and detector) apply the new revision -----------------------------------
        page.goto(f"{base}/#/cameras")
        applied = page.locator('#cameras tr[data-camera="cam1"] td.rev-applied')
        applied.get_by_text(f"{head + 1} / {head + 1}", exact=True).wait_for()

        # -- associations --------------------------------------------------------------------------------
        page.goto(f"{base}/#/associations")
        page.locator("#associations tbody tr", has_text="cam1 / gate").wait_for()
        _shot(page, "associations.png")

        # -- the map shows the occupancy the running pipeline publishes for the new zone -----------------
        live = eventually(
            lambda: [z for z in client.get("/campus/occupancy").json()["zones"] if z["zone"] == ZONE_NAME],
            what="the tracker's occupancy for the drawn zone",
            timeout_s=START_TIMEOUT_S,
            interval_s=0.2,
        )
        page.goto(f"{base}/#/map")
        zone_bubble = page.locator(f'circle.bubble[data-zone="cam1/{ZONE_NAME}"]')
        zone_bubble.wait_for()

        def api_people() -> int:
            zones = client.get("/campus/occupancy").json()["zones"]
            return int(next(z["people"] for z in zones if z["zone"] == ZONE_NAME))

        # the map polls every 2 s; people walk in and out meanwhile
        with contextlib.suppress(AssertionError):  # asserted just below, with the values
            eventually(
                lambda: int(zone_bubble.get_attribute("data-people") or -1) == api_people(),
                what="the map's bubble shows the API's count",
                timeout_s=30,  # people walk in and out between the two reads: wait for a moment they agree
                interval_s=0.5,
            )
        assert int(zone_bubble.get_attribute("data-people") or -1) == api_people()
        assert live[0]["camera_id"] == "cam1"
        # people tracked by the running pipeline: dots at their campus-map foot points, labelled with short
        # display ids of their global ids (the tracker's own ``cam1-<track>-<epoch>`` until
        # re-identification gives another, shown as ``cam1-<track>``; the full id in the tooltip)
        page.locator('circle.person[data-camera="cam1"]').first.wait_for()
        # one evaluation reads a dot and the labels of the same drawing (the map redraws every 2 s)
        gid, labelled = page.evaluate(
            """() => [document.querySelector('circle.person[data-camera="cam1"]').dataset.globalId,
                      Object.fromEntries([...document.querySelectorAll('text.person-id')]
                        .map((t) => [t.dataset.globalId, t.textContent]))]"""
        )
        assert gid.startswith("cam1-"), gid
        assert gid in labelled, (gid, labelled)
        assert labelled[gid] == gid.rsplit("-", 1)[0], (gid, labelled)  # short: cam1-<track>
        people_now = client.get("/campus/people").json()
        assert people_now["cameras"] == ["cam1"]
        assert all(p["foot_map_m"] is not None and p["global_id"] for p in people_now["people"])
        _shot(page, "map-pipeline.png")

        # -- today's flows (a matched identity) and a crowd alert (a crowding event) ---------------------
        tree = TopicTree(topic_prefix)
        walk = IdentityMessage(
            camera_id="cam2",
            captured_at=dt.datetime.now(dt.UTC),
            producer="reid/browser-test",
            track_id=3,
            global_id=gid,
            matched=True,
            from_camera_id="cam1",
            from_line="gate",
            travel_s=12.0,
        )
        crowding = EventMessage(
            camera_id="cam2",
            captured_at=dt.datetime.now(dt.UTC),
            producer="tracker/browser-test",
            type="crowding",
            frame_index=1,
            zone=CAM2_ALERT_ZONE["name"],
            people=PEOPLE_ON_STEPS,
            active=True,
        )
        for t, m in ((tree.identity("cam2").name, walk), (tree.events("cam2").name, crowding)):
            publish.single(t, encode(m), qos=1, hostname="127.0.0.1", port=mosquitto.port)
        page.locator('line.flow[data-from="cam1"][data-to="cam2"][data-walks="1"]').wait_for()
        assert "cam1 → cam2: 1 walk (gate → gate)" in page.locator("#flows").inner_text()
        page.locator(f'#alerts .alert[data-zone="cam2/{CAM2_ALERT_ZONE["name"]}"]').wait_for()
        assert f"{PEOPLE_ON_STEPS} people" in page.locator("#alerts").inner_text()
        steps = page.locator(f'circle.bubble[data-zone="cam2/{CAM2_ALERT_ZONE["name"]}"]')
        assert "crowded" in (steps.get_attribute("class") or "")

        # -- a crowded zone raises a crowd alert -----------------------------------------------------------
        topic = TopicTree(topic_prefix).occupancy("cam2")
        message = OccupancyMessage(
            camera_id="cam2",
            captured_at=dt.datetime.now(dt.UTC),
            producer="tracker/browser-test",
            area="test plaza",
            people_in_view=PEOPLE_IN_ZONE,
            zones=(ZoneOccupancy(zone=CAM2_ZONE["name"], people=PEOPLE_IN_ZONE, crowded=True),),
        )
        publish.single(
            topic.name, encode(message), qos=1, retain=True, hostname="127.0.0.1", port=mosquitto.port
        )
        eventually(
            lambda: any(
                z["zone"] == CAM2_ZONE["name"] and z["people"] == PEOPLE_IN_ZONE
                for z in client.get("/campus/occupancy").json()["zones"]
            ),
            what="the config API sees the published occupancy",
            timeout_s=START_TIMEOUT_S,
            interval_s=0.2,
        )
        page.goto(f"{base}/#/map")
        bubble = page.locator(
            f'circle.bubble[data-zone="cam2/{CAM2_ZONE["name"]}"][data-people="{PEOPLE_IN_ZONE}"]'
        )
        bubble.wait_for()
        assert "crowded" in (bubble.get_attribute("class") or "")
        page.locator("#alerts .alert", has_text=CAM2_ZONE["name"]).wait_for()
        page.locator("line.flow").first.wait_for()
        page.locator("circle.person").first.wait_for()
        _shot(page, "map.png")

        # -- readable on a phone -------------------------------------------------------------------------
        page.set_viewport_size(PHONE)
        page.goto(f"{base}/#/cameras")
        row.locator('[data-status="online"]').wait_for()
        _shot(page, "cameras-phone.png")
        page.goto(f"{base}/#/map")
        bubble.wait_for()
        _shot(page, "map-phone.png")
        assert not errors, errors
