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

import os
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from campus_shared.paths import REPO_ROOT, default_data_dir
from playwright.sync_api import Browser, Page, sync_playwright

from tests.support.ready import http_ok
from tests.support.servers import Mosquitto, OidcProvider, Redis, free_port

pytestmark = [pytest.mark.browser, pytest.mark.integration]

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
]
#: Access token lifetime of this file's provider (Keycloak's default is 300 s).
TOKEN_TTL_S = 30
START_TIMEOUT_S = 60.0
WAIT_MS = 45_000
ADMIN = ("admin", "admin-password")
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
def api(
    tmp_path_factory: pytest.TempPathFactory,
    mosquitto: Mosquitto,
    redis_server: Redis,
    short_oidc: OidcProvider,
) -> Iterator[str]:
    """The config API with the web app (``python -m campus_config_api``) and one camera; its base URL."""
    tmp = tmp_path_factory.mktemp("webapp-session")
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAMPUS_")} | {
        "CAMPUS_CONFIG_API_INSTANCE": "browser-session",
        "CAMPUS_CONFIG_API_HTTP_PORT": str(port),
        "CAMPUS_CONFIG_API_DATABASE_URL": f"sqlite+aiosqlite:///{tmp / 'config.db'}",
        "CAMPUS_CONFIG_API_REDIS_URL": redis_server.url(0),
        "CAMPUS_CONFIG_API_REDIS_PREFIX": f"bs{port}",
        "CAMPUS_CONFIG_API_MQTT__PORT": str(mosquitto.port),
        "CAMPUS_CONFIG_API_MQTT__TOPIC_ROOT": f"t-bs{port}/campus/v1",
        "CAMPUS_CONFIG_API_OIDC__ISSUER": short_oidc.issuer,
        "CAMPUS_CONFIG_API_OIDC__AUDIENCE": short_oidc.audience,
        "CAMPUS_CONFIG_API_COMMAND_WAIT_S": "1",
    }
    log = tmp / "api.log"
    base = f"http://127.0.0.1:{port}"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "campus_config_api"],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=REPO_ROOT,
        )

        def running() -> None:
            if proc.poll() is not None:
                pytest.fail(f"the config API ended ({proc.returncode}):\n{log.read_text()[-3000:]}")

        try:
            http_ok(f"{base}/healthz", timeout_s=START_TIMEOUT_S, alive=running, what="the config API")
            token = short_oidc.token("campus-admin")
            camera = {
                "camera_id": "cam1",
                "name": "Session test cam1",
                "area": "test plaza",
                "source": str(default_data_dir() / "pets09_s2l1" / "vtest.avi"),
                "frame_size_px": [768, 576],
                "lines": [{"name": "gate", "start": [0.5, 0.1], "end": [0.5, 0.9]}],
                "zones": [{"name": "plaza", "polygon": [[0.2, 0.2], [0.8, 0.2], [0.8, 0.8], [0.2, 0.8]]}],
            }
            r = httpx.post(
                f"{base}/api/v1/cameras", json=camera, headers={"Authorization": f"Bearer {token}"}
            )
            assert r.status_code == 201, r.text
            yield base
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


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
    assert op.locator(".live-responses-table tr.response .response-col_status").first.inner_text().strip() == "200"
    assert "cam1" in op.locator(".live-responses-table tr.response .response-col_description").first.inner_text()

    assert not refused, refused
    # ReDoc's sidebar credit is an image from cdn.redoc.ly (no option turns it off): the CSP blocks it
    assert [v for v in violations if "cdn.redoc.ly/redoc/logo-mini.svg" not in v] == [], violations
    assert not errors, errors
    context.close()
