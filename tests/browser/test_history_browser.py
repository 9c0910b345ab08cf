"""The web app's History page in Debian's Chromium (Playwright): a viewer signs in through the OIDC provider,
opens History, picks day buckets over the shared history fixtures (tests/support/history_fixture.py) that
sit in a real InfluxDB 1.6.7, and sees one chart line per key with the fixture's values, the table, and a
CSV download; an empty range says so. The config API runs as a process reading InfluxQL over /query."""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import Iterator

import httpx
import pytest
from campus_ingest.adapters.influx import InfluxSettings, V1Sink
from playwright.sync_api import Browser, Page

from tests.support.browser import SCREENSHOTS
from tests.support.config_api_process import api_env, config_api
from tests.support.history_fixture import LINES, ZONE
from tests.support.servers import InfluxDB1, Mosquitto, OidcProvider, Redis, free_port

pytestmark = [pytest.mark.browser, pytest.mark.integration]

WAIT_MS = 45_000
VIEWER = ("viewer", "viewer-password")


@pytest.fixture(scope="module")
def history_db(influxdb1: InfluxDB1) -> Iterator[str]:
    db = f"b_{uuid.uuid4().hex[:10]}"

    async def write() -> None:
        sink = V1Sink(InfluxSettings(url=influxdb1.url, api="v1", database=db))
        try:
            await sink.prepare()
            await sink.write(("\n".join(LINES) + "\n").encode())
        finally:
            await sink.close()

    asyncio.run(write())
    yield db
    influxdb1.drop_database(db)


@pytest.fixture(scope="module")
def api(
    tmp_path_factory: pytest.TempPathFactory,
    mosquitto: Mosquitto,
    redis_server: Redis,
    oidc: OidcProvider,
    influxdb1: InfluxDB1,
    history_db: str,
) -> Iterator[str]:
    tmp = tmp_path_factory.mktemp("history-browser")
    port = free_port()
    env = api_env(
        instance="browser-history",
        port=port,
        database=tmp / "config.db",
        redis=redis_server,
        redis_prefix=f"bh{port}",
        mosquitto=mosquitto,
        topic_root=f"t-bh{uuid.uuid4().hex[:8]}/campus/v1",
        oidc=oidc,
        CAMPUS_CONFIG_API_HISTORY__URL=influxdb1.url,
        CAMPUS_CONFIG_API_HISTORY__DATABASE=history_db,
        CAMPUS_CONFIG_API_HISTORY__TIMEZONE=ZONE,
    )
    with config_api(env, tmp / "api.log") as proc:
        # the roll-ups are tagged with line ids; the chart shows the names of the lines that still exist
        gate = {"id": "gate", "name": "Main gate", "start": [0.0, 0.5], "end": [1.0, 0.5]}
        r = httpx.post(
            f"{proc.base}/api/v1/cameras",
            json={"camera_id": "cam1", "name": "North", "area": "north", "lines": [gate]},
            headers={"Authorization": f"Bearer {oidc.token('campus-admin')}"},
        )
        assert r.status_code == 201, r.text
        yield proc.base


def _sign_in(page: Page, base: str, user: tuple[str, str]) -> None:
    page.goto(f"{base}/")
    page.locator("#sign-in").click()
    page.fill("#username", user[0])
    page.fill("#password", user[1])
    page.click("#kc-login")
    page.locator("#who").get_by_text(user[0]).wait_for()


@pytest.mark.timeout(300)
def test_a_viewer_charts_and_downloads_the_history(api: str, browser: Browser) -> None:
    # the browser's clock zone is the campus's, so its date inputs pick Zurich days
    context = browser.new_context(timezone_id=ZONE, accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(WAIT_MS)
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    _sign_in(page, api, VIEWER)
    page.locator('[data-nav="history"]').click()
    page.locator("#history-status").wait_for()
    page.select_option("#history-resolution", "day")
    page.fill("#history-from", "2026-03-02")
    page.locator("#history-from").dispatch_event("change")
    page.fill("#history-to", "2026-03-03")
    page.locator("#history-to").dispatch_event("change")
    page.locator("#history-status").get_by_text("4 rows").wait_for()

    # one line per key, points with the fixture's day totals (lines, day, Europe/Zurich)
    keys = page.locator("#history-chart .history-series").evaluate_all("els => els.map(e => e.dataset.key)")
    assert sorted(keys) == ["cam1 Main gate in", "cam1 Main gate out", "cam2 door in"]
    points = page.locator("#history-chart .history-point").evaluate_all(
        "els => els.map(e => [e.dataset.key, e.dataset.time, Number(e.dataset.value)])"
    )
    assert sorted(points) == [
        ["cam1 Main gate in", "2026-03-02T00:00:00+01:00", 3],
        ["cam1 Main gate in", "2026-03-03T00:00:00+01:00", 7],
        ["cam1 Main gate out", "2026-03-02T00:00:00+01:00", 5],
        ["cam2 door in", "2026-03-03T00:00:00+01:00", 7],
    ]
    assert page.locator("#history-legend .history-key").count() == 3
    assert page.locator("#history-table tbody tr").count() == 4

    # the camera filter and another kind
    page.select_option("#history-camera", label="All cameras")
    page.select_option("#history-kind", "occupancy")
    page.locator("#history-status").get_by_text("1 row,").wait_for()
    occ = page.locator("#history-chart .history-point").evaluate_all(
        "els => els.map(e => Number(e.dataset.value))"
    )
    assert occ == [3.0]  # the mean of the hours' means on 2 March (Zurich)

    # CSV of what is shown
    page.select_option("#history-kind", "lines")
    page.locator("#history-status").get_by_text("4 rows").wait_for()
    page.locator("#history-chart .history-point").nth(3).wait_for()
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "history.png"), full_page=True)
    with page.expect_download() as download_info:
        page.locator("#history-csv").click()
    path = download_info.value.path()
    lines = path.read_text().splitlines()
    assert lines[0] == "time,camera,area,line,line_name,direction,count"
    assert "2026-03-02T00:00:00+01:00,cam1,north,gate,Main gate,out,5" in lines
    assert "2026-03-03T00:00:00+01:00,cam2,north,door,,in,7" in lines
    assert len(lines) == 5

    # an empty range
    page.fill("#history-from", "2026-01-05")
    page.locator("#history-from").dispatch_event("change")
    page.fill("#history-to", "2026-01-06")
    page.locator("#history-to").dispatch_event("change")
    page.locator("#history-status").get_by_text("No data in this range.").wait_for()
    assert page.locator("#history-chart .history-point").count() == 0
    assert not errors, errors
    context.close()
