"""Floor-plan images are recognised from their bytes (PNG, JPEG, WebP, with their size); anything else,
SVG included, is refused; a placement puts the image's corners on the campus map."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from campus_config_api.core.images import InvalidImageError, PlanPlacement, sniff_image


@pytest.mark.parametrize(
    ("ext", "kind"), [(".png", "image/png"), (".jpg", "image/jpeg"), (".webp", "image/webp")]
)
def test_types_and_sizes_come_from_the_bytes(ext: str, kind: str) -> None:
    ok, data = cv2.imencode(ext, np.zeros((37, 53, 3), np.uint8))
    assert ok
    info = sniff_image(data.tobytes())
    assert (info.content_type, info.width_px, info.height_px) == (kind, 53, 37)


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"GIF89a....",
        b"<svg xmlns='http://www.w3.org/2000/svg'/>",
        b"\x89PNG\r\n\x1a\n",
        b"\xff\xd8\xff\xe0",
    ],
)
def test_anything_else_is_refused(data: bytes) -> None:
    with pytest.raises(InvalidImageError):
        sniff_image(data)


def test_placement_rotates_about_the_top_left_corner() -> None:
    p = PlanPlacement(origin_m=(1.0, 2.0), width_m=10.0, rotation_deg=0.0)
    assert p.to_map(1.0, 1.0, 0.5) == (11.0, 7.0)
    q = PlanPlacement(origin_m=(0.0, 0.0), width_m=10.0, rotation_deg=90.0)
    x, y = q.to_map(1.0, 0.0, 0.5)
    assert abs(x) < 1e-9
    assert abs(y - 10.0) < 1e-9
