"""The embedding wiring the detector service and the offline pipeline share (campus_detector.embedding)."""

from __future__ import annotations

import numpy as np
from campus_detector.core.detections import Detections
from campus_detector.embedding import embed_budget_for, embed_persons, media_time_s
from campus_shared.config import CameraConfig, Line


def _camera(handoff: bool) -> CameraConfig:
    line = Line(name="walk", start=(0.5, 0.0), end=(0.5, 1.0), handoff=handoff)
    return CameraConfig(camera_id="cam1", name="cam1", lines=(line,))


def test_the_budget_is_near_the_handoff_lines_only() -> None:
    near_box = [[0.45, 0.4, 0.52, 0.6]]  # foot point on the line
    far_box = [[0.0 + 0.01, 0.4, 0.06, 0.6]]
    handoff = embed_budget_for(_camera(True))
    counting = embed_budget_for(_camera(False))
    # the same region twice in a row (7 fps): only near a handoff line is it due again on the next frame
    for budget in (handoff, counting):
        assert budget.select(media_time_s(0, 7.0), near_box + far_box).tolist() == [0, 1]
    assert handoff.select(media_time_s(1, 7.0), near_box + far_box).tolist() == [0]
    assert counting.select(media_time_s(1, 7.0), near_box + far_box).tolist() == []


def test_no_embedder_no_embeddings() -> None:
    dets = Detections(
        np.array([[10.0, 10.0, 50.0, 120.0]], dtype=np.float32),
        np.array([0.9], dtype=np.float32),
        np.array([0], dtype=np.int64),
    )
    image = np.zeros((360, 640, 3), dtype=np.uint8)
    assert embed_persons(None, embed_budget_for(_camera(True)), 0.0, image, dets) == {}
