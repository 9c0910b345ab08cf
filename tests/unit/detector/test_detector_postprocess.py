"""NMS, class filter and remove-area filter."""

from __future__ import annotations

import numpy as np
from campus_detector.core.config import DetectorConfig
from campus_detector.core.detections import Detections
from campus_detector.core.filters import filter_classes, filter_remove_areas, foot_points_norm
from campus_detector.core.letterbox import letterbox_geometry
from campus_detector.core.nms import batched_nms_xyxy, nms_xyxy
from campus_detector.core.postprocess import finish_detections
from campus_detector.core.yolox import Candidates


def _dets(boxes: list[list[float]], scores: list[float], classes: list[int]) -> Detections:
    return Detections(
        np.asarray(boxes, dtype=np.float32),
        np.asarray(scores, dtype=np.float32),
        np.asarray(classes, dtype=np.int64),
    )


def test_nms_drops_overlapping_lower_score_and_keeps_disjoint() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [50, 50, 60, 60], [0, 0, 10, 10.5]], dtype=np.float32)
    scores = np.array([0.6, 0.9, 0.5, 0.3], dtype=np.float32)
    keep = nms_xyxy(boxes, scores, 0.45)
    assert keep.tolist() == [1, 2]


def test_nms_iou_threshold_is_exclusive_of_lower_overlap() -> None:
    # IoU of these two is 1/3: kept at 0.45, suppressed at 0.3.
    boxes = np.array([[0, 0, 10, 10], [5, 0, 15, 10]], dtype=np.float32)
    scores = np.array([0.9, 0.8], dtype=np.float32)
    assert nms_xyxy(boxes, scores, 0.45).tolist() == [0, 1]
    assert nms_xyxy(boxes, scores, 0.3).tolist() == [0]


def test_nms_empty() -> None:
    assert nms_xyxy(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), 0.5).shape == (0,)


def test_batched_nms_is_class_aware() -> None:
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10]], dtype=np.float32)
    scores = np.array([0.9, 0.8, 0.7], dtype=np.float32)
    classes = np.array([0, 24, 0], dtype=np.int64)
    keep = batched_nms_xyxy(boxes, scores, classes, 0.45)
    assert sorted(keep.tolist()) == [0, 1]


def test_class_filter_keeps_only_listed_classes() -> None:
    dets = _dets([[0, 0, 1, 1]] * 4, [0.9, 0.8, 0.7, 0.6], [0, 2, 24, 28])
    out = filter_classes(dets, [0, 24, 26, 28])
    assert out.class_ids.tolist() == [0, 24, 28]
    assert len(dets) == 4


def test_foot_point_is_bottom_centre_normalised() -> None:
    feet = foot_points_norm(np.array([[100, 50, 200, 150]], dtype=np.float32), (200, 400))
    np.testing.assert_allclose(feet, [[0.375, 0.75]])


def test_remove_area_drops_by_foot_point_not_by_overlap() -> None:
    # Frame 100 x 200 (h x w). Remove area: the bottom-left quarter in normalised coordinates.
    area = ((0.0, 0.5), (0.5, 0.5), (0.5, 1.0), (0.0, 1.0))
    dets = _dets(
        [
            [10, 60, 30, 90],  # foot (20, 90) -> (0.1, 0.9): inside -> dropped
            [10, 0, 30, 40],  # foot (20, 40) -> (0.1, 0.4): above the area -> kept
            [90, 20, 130, 80],  # overlaps the area but foot (110, 80) -> (0.55, 0.8): kept
        ],
        [0.9, 0.8, 0.7],
        [0, 0, 0],
    )
    out = filter_remove_areas(dets, [area], (100, 200))
    assert out.scores.tolist() == [np.float32(0.8), np.float32(0.7)]
    assert filter_remove_areas(dets, [], (100, 200)) is dets


def test_finish_detections_maps_clips_and_applies_remove_areas() -> None:
    geo = letterbox_geometry((200, 400), (100, 200))  # scale 0.5
    cands = Candidates(
        np.array([[10, 10, 30, 50], [11, 10, 31, 50], [150, 60, 220, 120], [0, 0, 10, 95]], dtype=np.float32),
        np.array([0.9, 0.8, 0.7, 0.6], dtype=np.float32),
        np.array([0, 0, 0, 0], dtype=np.int64),
    )
    cfg = DetectorConfig(
        input_hw=(128, 224), remove_areas_norm=(((0.0, 0.8), (0.1, 0.8), (0.1, 1.0), (0.0, 1.0)),)
    )
    dets = finish_detections(cands, geo, (200, 400), cfg)
    # Second box suppressed by the first; third clipped to the frame; fourth's foot (10, 190) is removed.
    np.testing.assert_allclose(dets.boxes_xyxy, [[20, 20, 60, 100], [300, 120, 400, 200]])
    assert dets.scores.tolist() == [np.float32(0.9), np.float32(0.7)]


def test_strongest_keeps_the_highest_scores_up_to_the_limit() -> None:
    n = 1500
    scores = np.linspace(0.01, 0.99, n, dtype=np.float32)[::-1].copy()
    np.random.default_rng(3).shuffle(scores)
    dets = Detections(np.zeros((n, 4), np.float32), scores, np.zeros(n, np.int64))
    kept = dets.strongest(1000)
    assert len(kept) == 1000
    assert float(kept.scores.min()) >= float(np.sort(scores)[-1000])
    assert dets.strongest(2000) is dets
