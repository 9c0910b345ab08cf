"""Area plans (floor plans / basemaps) on SQLite and PostgreSQL: an image checked from its bytes and
size-limited, admin to write, viewer to read; its placement on the campus map apart from the image."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import pytest
from campus_config_api.settings import ConfigApiSettings

from tests.integration.config_api.conftest import run_api
from tests.support.servers import OidcProvider

pytestmark = pytest.mark.integration

PLAN_LIMIT = 20_000
URL = "/api/v1/areas/north%20plaza/plan"


def _image(ext: str, width: int = 64, height: int = 40) -> bytes:
    picture = np.full((height, width, 3), 200, np.uint8)
    cv2.line(picture, (0, 0), (width - 1, height - 1), (30, 30, 30), 2)
    ok, data = cv2.imencode(ext, picture)
    assert ok
    return data.tobytes()


async def test_plan_upload_placement_and_roles(
    api_settings_factory: Callable[..., ConfigApiSettings], oidc: OidcProvider
) -> None:
    async with run_api(api_settings_factory(plan_max_bytes=PLAN_LIMIT), oidc) as api:
        admin, viewer = api.auth(), api.auth("campus-viewer")
        assert (await api.http.get(URL, headers=viewer)).status_code == 404
        # placement before an image: nothing to place
        place = {"origin_m": [10.0, 5.0], "width_m": 32.0, "rotation_deg": 90.0}
        r = await api.http.put(f"{URL}/placement", json=place, headers=admin)
        assert r.status_code == 404, r.text

        png = _image(".png")
        # a viewer may not upload
        r = await api.http.put(f"{URL}/image", content=png, headers={**viewer, "Content-Type": "image/png"})
        assert r.status_code == 403, r.text
        # the type comes from the bytes, whatever the client says
        r = await api.http.put(f"{URL}/image", content=png, headers={**admin, "Content-Type": "image/jpeg"})
        assert r.status_code == 200, r.text
        out: dict[str, Any] = r.json()
        assert (out["content_type"], out["width_px"], out["height_px"]) == ("image/png", 64, 40)
        assert out["placement"] is None
        assert out["updated_by"] == "campus-admin"

        r = await api.http.get(f"{URL}/image", headers=viewer)
        assert r.status_code == 200
        assert r.headers["content-type"] == "image/png"
        assert r.content == png

        # refused: not an image, an SVG (it can carry script), a truncated PNG, too large
        for bad in (b"hello", b'<svg xmlns="http://www.w3.org/2000/svg"></svg>', png[:20]):
            r = await api.http.put(f"{URL}/image", content=bad, headers=admin)
            assert r.status_code == 422, (bad[:10], r.text)
            assert r.headers["content-type"] == "application/problem+json"
        big = _image(".png", 400, 300) + b"\0" * PLAN_LIMIT
        r = await api.http.put(f"{URL}/image", content=big, headers=admin)
        assert r.status_code == 413, r.text
        assert "PLAN_MAX_BYTES" in r.json()["detail"]

        # placement: the corners in map metres (rotated a quarter turn clockwise as drawn)
        r = await api.http.put(f"{URL}/placement", json={**place, "width_m": -1}, headers=admin)
        assert r.status_code == 422
        r = await api.http.put(f"{URL}/placement", json=place, headers=viewer)
        assert r.status_code == 403
        r = await api.http.put(f"{URL}/placement", json=place, headers=admin)
        assert r.status_code == 200, r.text
        corners = r.json()["corners_m"]
        expected = [(10.0, 5.0), (10.0, 37.0), (-10.0, 37.0), (-10.0, 5.0)]  # height 32 * 40/64 = 20
        for (x, y), (ex, ey) in zip(corners, expected, strict=True):
            assert abs(x - ex) < 1e-6
            assert abs(y - ey) < 1e-6

        # a new image keeps the placement (JPEG and WebP are read too)
        for ext, kind in ((".jpg", "image/jpeg"), (".webp", "image/webp")):
            r = await api.http.put(f"{URL}/image", content=_image(ext, 50, 30), headers=admin)
            assert r.status_code == 200, r.text
            assert (r.json()["content_type"], r.json()["width_px"], r.json()["height_px"]) == (kind, 50, 30)
            assert r.json()["placement"] == place
        listed = (await api.http.get("/api/v1/areas/plans", headers=viewer)).json()
        assert [p["area"] for p in listed] == ["north plaza"]

        assert (await api.http.delete(URL, headers=viewer)).status_code == 403
        assert (await api.http.delete(URL, headers=admin)).status_code == 204
        assert (await api.http.get(f"{URL}/image", headers=viewer)).status_code == 404
