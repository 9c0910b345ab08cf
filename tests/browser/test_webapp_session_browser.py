"""The API docs and the web app's session in Debian's Chromium (Playwright), against the config API as a
process and an OIDC provider whose access tokens last 30 s (a setting of the test provider only).

- ``/docs`` (Swagger UI) and ``/redoc`` render the operations with every request outside 127.0.0.1 refused
  (offline) and no CSP violation; Swagger's "Authorize" signs in through the provider (authorization code +
  PKCE) and "Try it out" then gets a 200 with that token.
- A viewer sees read-only settings and drawing pages: no Save button anywhere.
- An admin edits for 2 minutes (four token lifetimes) with no sign-in prompt: the app renews its token with
  the refresh-token grant before it expires.
"""

from __future__ import annotations

import datetime as dt
import re
import time
import uuid
from collections.abc import Iterator
from typing import Any

import cv2
import httpx
import numpy as np
import pytest
from campus_shared.codec import encode
from campus_shared.schemas.v1 import OccupancyMessage, ZoneOccupancy
from campus_shared.topics import TopicTree
from paho.mqtt import publish
from playwright.sync_api import Browser, FloatRect, Page

from tests.support.browser import SCREENSHOTS
from tests.support.config_api_process import api_env, config_api
from tests.support.servers import Mosquitto, OidcProvider, Redis, free_port

pytestmark = [pytest.mark.browser, pytest.mark.integration]

#: Access token lifetime of this file's provider (Keycloak's default is 300 s).
TOKEN_TTL_S = 30
WAIT_MS = 45_000
ADMIN = ("admin", "admin-password")
ZONE_CAPACITY = 2
VIEWER = ("viewer", "viewer-password")


@pytest.fixture(scope="module")
def short_oidc() -> Iterator[OidcProvider]:
    server = OidcProvider(access_token_ttl_s=TOKEN_TTL_S)
    try:
        server.start()
        yield server
    finally:
        server.stop()


@pytest.fixture(scope="module")
def topic_root() -> str:
    return f"t-bs{uuid.uuid4().hex[:8]}/campus/v1"


@pytest.fixture(scope="module")
def api(
    topic_root: str,
    tmp_path_factory: pytest.TempPathFactory,
    mosquitto: Mosquitto,
    redis_server: Redis,
    short_oidc: OidcProvider,
) -> Iterator[str]:
    """The config API with the web app (``python -m campus_config_api``) and one camera; its base URL."""
    tmp = tmp_path_factory.mktemp("webapp-session")
    port = free_port()
    env = api_env(
        instance="browser-session",
        port=port,
        database=tmp / "config.db",
        redis=redis_server,
        redis_prefix=f"bs{port}",
        mosquitto=mosquitto,
        topic_root=topic_root,
        oidc=short_oidc,
        CAMPUS_CONFIG_API_COMMAND_WAIT_S="1",
        # no clock-skew leeway: an expired token is refused at once, so only a renewed one keeps working
        CAMPUS_CONFIG_API_OIDC__LEEWAY_S="0",
    )
    with config_api(env, tmp / "api.log") as proc:
        token = short_oidc.token("campus-admin")
        camera = {
            "camera_id": "cam1",
            "name": "Session test cam1",
            "area": "test plaza",
            "source": "pets09_s2l1/vtest.avi",  # under the media folder; the box's setting opens it
            "frame_size_px": [768, 576],
            "lines": [{"name": "gate", "start": [0.5, 0.1], "end": [0.5, 0.9]}],
            "zones": [
                {
                    "name": "plaza",
                    "polygon": [[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]],
                    "capacity": ZONE_CAPACITY,
                }
            ],
            "map_calibration": {
                "method": "homography",
                "pairs": [
                    {"image": [0.0, 0.0], "map_m": [0.0, 0.0]},
                    {"image": [1.0, 0.0], "map_m": [30.0, 0.0]},
                    {"image": [1.0, 1.0], "map_m": [30.0, 20.0]},
                    {"image": [0.0, 1.0], "map_m": [0.0, 20.0]},
                ],
            },
        }
        r = httpx.post(
            f"{proc.base}/api/v1/cameras", json=camera, headers={"Authorization": f"Bearer {token}"}
        )
        assert r.status_code == 201, r.text
        yield proc.base


def _shot(page: Page, name: str) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / name), full_page=True)


def _offline(page: Page, refused: list[str]) -> None:
    """Every request outside 127.0.0.1 is aborted (and recorded): the page must do without them."""

    def handle(route: Any) -> None:
        url = route.request.url
        if url.startswith(("http://127.0.0.1", "data:", "blob:")):
            route.continue_()
        else:
            refused.append(url)
            route.abort()

    page.route("**/*", handle)


def _csp_watch(page: Page, violations: list[str]) -> None:
    page.on(
        "console",
        lambda m: violations.append(m.text) if "Content Security Policy" in m.text else None,
    )


def _sign_in_form(page: Page, user: tuple[str, str]) -> None:
    page.fill("#username", user[0])
    page.fill("#password", user[1])
    page.click("#kc-login")


@pytest.mark.timeout(300)
def test_docs_render_offline_and_sign_in_through_the_provider(api: str, browser: Browser) -> None:
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    refused: list[str] = []
    violations: list[str] = []
    errors: list[str] = []
    _offline(page, refused)
    _csp_watch(page, violations)
    page.on("pageerror", lambda e: errors.append(str(e)))

    page.goto(f"{api}/redoc")
    page.get_by_text("CampusTrack config API").first.wait_for()
    page.locator("[data-section-id^='tag/'], [data-section-id^='operation/']").first.wait_for()
    assert page.locator("[data-section-id^='operation/']").count() > 30

    page.goto(f"{api}/docs")
    page.locator(".opblock").first.wait_for()
    assert page.locator(".opblock").count() > 30
    assert page.locator(".opblock-summary-path", has_text="/api/v1/cameras/{camera_id}/config").count() >= 1
    _shot(page, "docs.png")

    # "Authorize": the OpenID Connect scheme, authorization code + PKCE, through the provider's login page
    page.click("button.authorize")
    # (Swagger offers every grant the discovery document lists; the web app's client has this one)
    dialog = page.locator(".auth-container", has_text="authorization_code with PKCE")
    assert dialog.locator("input[data-name=clientId]").input_value() == "campus-spa"
    assert dialog.locator("input[data-value=openid]").is_checked()
    with page.expect_popup() as popup_info:
        dialog.locator("button.authorize").click()
    popup = popup_info.value
    popup.locator("#username").wait_for()
    _sign_in_form(popup, ADMIN)
    popup.wait_for_event("close")
    dialog.locator("button", has_text="Logout").wait_for()
    page.locator("button.close-modal").click()

    # "Try it out" with the token Swagger got
    op = page.locator(".opblock-get", has=page.locator(".opblock-summary-path[data-path='/api/v1/cameras']"))
    op.locator(".opblock-summary").click()
    op.locator("button.try-out__btn").click()
    op.locator("button.execute").click()
    op.locator(".live-responses-table tr.response .response-col_status").first.wait_for()
    assert (
        op.locator(".live-responses-table tr.response .response-col_status").first.inner_text().strip()
        == "200"
    )
    assert (
        "cam1" in op.locator(".live-responses-table tr.response .response-col_description").first.inner_text()
    )

    assert not refused, refused
    # ReDoc's sidebar credit is an image from cdn.redoc.ly (no option turns it off): the CSP blocks it
    assert [v for v in violations if "cdn.redoc.ly/redoc/logo-mini.svg" not in v] == [], violations
    assert not errors, errors
    context.close()


def _sign_in_app(page: Page, base: str, user: tuple[str, str]) -> None:
    page.goto(f"{base}/")
    page.locator("#sign-in").click()
    _sign_in_form(page, user)
    page.locator("#who").get_by_text(user[0]).wait_for()


SAVE = re.compile(r"save|associate|remove|delete", re.IGNORECASE)


@pytest.mark.timeout(300)
def test_a_viewer_cannot_reach_a_save_button(api: str, browser: Browser) -> None:
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, VIEWER)
    assert "viewer" in page.locator("#who").inner_text()
    page.locator('#cameras tr[data-camera="cam1"]').wait_for()
    assert page.locator("#refresh-all").count() == 0

    page.goto(f"{api}/#/cameras/cam1/settings")
    page.locator("#read-only").wait_for()
    assert page.locator("#save").count() == 0
    assert page.locator("#settings-fields").get_attribute("disabled") is not None
    controls = page.locator("#settings input, #settings select, #settings textarea")
    assert controls.count() > 10
    assert all(c.is_disabled() for c in controls.all())
    assert page.get_by_role("button", name=SAVE).count() == 0
    # settings in plain words, basic first, the rest folded; zones and lines are not JSON here
    form_text = page.locator("#settings").inner_text()
    for developer_words in ("seed:", "conf_thres", "nsa kalman", "nsa_kalman"):
        assert developer_words not in form_text.lower(), developer_words
    assert page.get_by_label("Minimum detection confidence").is_visible()
    assert not page.get_by_label("Smooth less when detections are confident").is_visible()
    assert page.locator("#settings textarea").count() == 0
    assert "1 zone, 1 line" in page.locator("#drawn-summary").inner_text()
    assert "map calibration: homography" in page.locator("#drawn-summary").inner_text()
    _shot(page, "settings-viewer.png")
    page.locator("#advanced > summary").click()
    assert page.get_by_label("Smooth less when detections are confident").is_visible()

    page.goto(f"{api}/#/cameras/cam1/draw")
    page.locator("#read-only").wait_for()
    page.locator("#snapshot-note").get_by_text("snapshot", exact=False).wait_for()
    assert page.locator("#save-drawing").count() == 0
    assert page.locator("[data-tool]").count() == 0
    page.locator("#items button", has_text="plaza").click()
    assert all(c.is_disabled() for c in page.locator("#props input").all())
    assert page.get_by_role("button", name=SAVE).count() == 0

    page.goto(f"{api}/#/associations")
    page.locator("#read-only").wait_for()
    assert page.locator("#assoc-form").count() == 0
    assert page.get_by_role("button", name=SAVE).count() == 0
    assert not errors, errors
    context.close()


#: How long the admin keeps editing: four lifetimes of the provider's access tokens.
EDIT_FOR_S = 120.0
#: The admin's pace between two saves (the user's think time, not a wait for anything).
EDIT_EVERY_MS = 15_000


@pytest.mark.timeout(400)
def test_an_admin_edits_for_two_minutes_across_30_s_tokens_without_a_sign_in_prompt(
    api: str, browser: Browser, short_oidc: OidcProvider
) -> None:
    context = browser.new_context()
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, ADMIN)
    # from here on, the browser must never be sent to the provider's login page again
    left: list[str] = []
    page.on(
        "framenavigated",
        lambda f: left.append(f.url) if f == page.main_frame and not f.url.startswith(api) else None,
    )
    token = short_oidc.token("campus-admin")
    headers = {"Authorization": f"Bearer {token}"}
    start_rev = httpx.get(f"{api}/api/v1/cameras/cam1", headers=headers).json()["revision"]
    first = page.evaluate("() => JSON.parse(sessionStorage.getItem('campustrack.auth')).token")
    saves = 0
    end = time.monotonic() + EDIT_FOR_S
    while time.monotonic() < end or saves < 2:
        saves += 1
        if saves % 2:
            page.goto(f"{api}/#/cameras/cam1/settings")
            page.fill("#f-name", f"Session test cam1, edit {saves}")
            page.click("#save")
        else:
            page.goto(f"{api}/#/cameras/cam1/draw")
            page.locator("#items button", has_text="plaza").click()
            page.get_by_label("Capacity (people, empty: none)").fill(str(100 + saves))  # always a change
            page.click("#save-drawing")
        page.locator("#toast").get_by_text(f"Saved: revision {start_rev + saves}").wait_for()
        assert page.locator("#sign-in").count() == 0
        page.wait_for_timeout(EDIT_EVERY_MS)
    held: dict[str, Any] = page.evaluate("() => JSON.parse(sessionStorage.getItem('campustrack.auth'))")
    assert held["renewals"] >= EDIT_FOR_S // TOKEN_TTL_S - 1, held["renewals"]
    assert held["token"] != first
    assert held["lifetimeMs"] == TOKEN_TTL_S * 1000
    config = httpx.get(
        f"{api}/api/v1/cameras/cam1/config", headers={"Authorization": f"Bearer {held['token']}"}
    )
    assert config.status_code == 200  # the app's current token is a valid one
    assert config.json()["revision"] == start_rev + saves
    assert not left, left
    assert not errors, errors
    context.close()


def _overlap(a: FloatRect | None, b: FloatRect | None) -> bool:
    assert a is not None
    assert b is not None
    return not (
        a["x"] + a["width"] <= b["x"]
        or b["x"] + b["width"] <= a["x"]
        or a["y"] + a["height"] <= b["y"]
        or b["y"] + b["height"] <= a["y"]
    )


@pytest.mark.timeout(300)
def test_a_draft_blocks_save_and_an_unchanged_save_writes_no_revision(
    api: str, browser: Browser, short_oidc: OidcProvider
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, ADMIN)
    headers = {"Authorization": f"Bearer {short_oidc.token('campus-admin')}"}

    def head() -> int:
        return int(httpx.get(f"{api}/api/v1/cameras/cam1", headers=headers).json()["revision"])

    page.goto(f"{api}/#/cameras/cam1/draw")
    page.locator("#snapshot-note").get_by_text("snapshot", exact=False).wait_for()
    before = head()
    # a 2-point zone: Save refuses with a message, nothing is written, the draft stays
    page.click('[data-tool="zones"]')
    box = page.locator("#overlay").bounding_box()
    assert box is not None
    for fx, fy in ((0.1, 0.1), (0.3, 0.1)):
        page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
    page.click("#save-drawing")
    message = page.locator("#draft-blocks-save")
    message.wait_for()
    assert "2 of at least 3 points" in message.inner_text()
    assert page.locator("polyline.draft").count() == 1
    assert head() == before
    page.click("#cancel-tool")

    # nothing changed: the API keeps the head, the app says so
    page.click("#save-drawing")
    page.locator("#toast").get_by_text(f"Nothing changed: still revision {before}").wait_for()
    assert head() == before
    # the toast stays clear of the side panel
    assert not _overlap(page.locator("#toast").bounding_box(), page.locator(".panel").bounding_box())

    page.goto(f"{api}/#/cameras/cam1/settings")
    page.locator("#save").click()
    page.locator("#toast").get_by_text(f"Nothing changed: still revision {before}").wait_for()
    assert head() == before
    # local time, not ISO
    assert "T" not in page.locator("#main p.muted").first.inner_text().split("last change")[-1]
    assert not errors, errors
    context.close()


def _publish_occupancy(mosquitto: Mosquitto, topic_root: str, people: int, *, crowded: bool) -> None:
    message = OccupancyMessage(
        camera_id="cam1",
        captured_at=dt.datetime.now(dt.UTC),
        producer="tracker/browser-test",
        area="test plaza",
        people_in_view=people,
        zones=(ZoneOccupancy(zone="plaza", people=people, crowded=crowded),),
    )
    topic = TopicTree(topic_root).occupancy("cam1").name
    publish.single(topic, encode(message), qos=1, retain=True, hostname="127.0.0.1", port=mosquitto.port)


@pytest.mark.timeout(300)
def test_map_keeps_the_users_view_and_reds_only_alerted_zones(
    api: str, browser: Browser, mosquitto: Mosquitto, topic_root: str
) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, VIEWER)
    svg = page.locator("#campus-map")

    def polls() -> int:
        return int(svg.get_attribute("data-polls") or 0)

    def after_polls(n: int) -> None:
        target = polls() + n
        page.wait_for_function(
            f"() => Number(document.querySelector('#campus-map').dataset.polls) >= {target}"
        )

    # over capacity but not crowded by the tracker's rule (no alert): not red, and the alert list says none
    _publish_occupancy(mosquitto, topic_root, ZONE_CAPACITY + 1, crowded=False)
    page.goto(f"{api}/#/map")
    bubble = page.locator(f'circle.bubble[data-zone="cam1/plaza"][data-people="{ZONE_CAPACITY + 1}"]')
    bubble.wait_for()
    assert "crowded" not in (bubble.get_attribute("class") or "")
    assert page.locator("#alerts .alert").count() == 0

    # a scale bar with a round length and a north arrow
    assert int(page.locator("#scale-bar").get_attribute("data-metres") or 0) in (1, 2, 5, 10, 20, 50)
    assert (page.locator("#scale-bar text").text_content() or "").endswith(" m")
    page.locator("#north-arrow").wait_for()

    # the user's zoom and pan survive the polls (no re-fit)
    fitted = svg.get_attribute("viewBox")
    page.click("#zoom-in")
    page.click("#zoom-in")
    svg.focus()
    page.keyboard.press("ArrowRight")
    zoomed = svg.get_attribute("viewBox")
    assert zoomed != fitted
    after_polls(2)
    assert svg.get_attribute("viewBox") == zoomed
    page.click("#zoom-fit")
    assert svg.get_attribute("viewBox") == fitted

    # crowded by the tracker: red exactly when the alert is listed
    _publish_occupancy(mosquitto, topic_root, ZONE_CAPACITY + 2, crowded=True)
    red = page.locator(f'circle.bubble.crowded[data-zone="cam1/plaza"][data-people="{ZONE_CAPACITY + 2}"]')
    red.wait_for()
    page.locator('#alerts .alert[data-zone="cam1/plaza"]').wait_for()
    _publish_occupancy(mosquitto, topic_root, 0, crowded=False)
    page.locator('circle.bubble[data-zone="cam1/plaza"][data-people="0"]').wait_for()
    assert "crowded" not in (
        page.locator('circle.bubble[data-zone="cam1/plaza"]').get_attribute("class") or ""
    )
    assert page.locator("#alerts .alert").count() == 0
    assert not errors, errors
    context.close()


@pytest.mark.timeout(300)
def test_an_admin_uploads_and_places_a_floor_plan_that_a_viewer_sees(
    api: str, browser: Browser, tmp_path_factory: pytest.TempPathFactory
) -> None:
    picture = np.full((200, 300, 3), 235, np.uint8)
    cv2.rectangle(picture, (20, 20), (280, 180), (90, 90, 90), 4)
    plan = tmp_path_factory.mktemp("plan") / "floor.png"
    cv2.imwrite(str(plan), picture)
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, ADMIN)
    page.goto(f"{api}/#/map")
    page.locator("#plan-form").wait_for()
    # a wrong file is refused with the API's reason, at the form
    text_file = plan.with_suffix(".txt")
    text_file.write_text("not an image")
    page.fill("#plan-area", "test plaza")
    page.set_input_files("#plan-file", str(text_file))
    page.click("#plan-save")
    page.locator("#plan-errors").get_by_text("not a PNG, JPEG or WebP image").wait_for()
    # the real one, placed 40 m wide from (-5, -5)
    page.set_input_files("#plan-file", str(plan))
    page.fill("#plan-x", "-5")
    page.fill("#plan-y", "-5")
    page.fill("#plan-width", "40")
    page.click("#plan-save")
    image = page.locator('#campus-map image.plan[data-area="test plaza"]')
    image.wait_for()
    assert image.get_attribute("width") == "40"
    assert abs(float(image.get_attribute("height") or 0) - 40 * 200 / 300) < 1e-6
    assert (image.get_attribute("href") or "").startswith("blob:")
    assert "40 m wide" in page.locator('#plans li[data-area="test plaza"]').inner_text()
    # the map was fitted again to take the plan in: its corner (-5, -5) is in view
    x, y, _, _ = (float(v) for v in (page.locator("#campus-map").get_attribute("viewBox") or "").split())
    assert x <= -5
    assert y <= -5
    _shot(page, "map-plan.png")
    context.close()

    viewer = browser.new_context()
    page = viewer.new_page()
    page.set_default_timeout(WAIT_MS)
    page.on("pageerror", lambda e: errors.append(str(e)))
    _sign_in_app(page, api, VIEWER)
    page.goto(f"{api}/#/map")
    page.locator('#campus-map image.plan[data-area="test plaza"]').wait_for()
    assert page.locator("#plan-form").count() == 0
    assert not errors, errors
    viewer.close()
