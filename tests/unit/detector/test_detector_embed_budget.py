"""Unit tests of the detector's embedding budget (times are media seconds, ``frame index / fps``)."""

from __future__ import annotations

import numpy as np
import pytest
from campus_detector.core.embed_budget import NEAR_LINE_EVERY_S, EmbedBudget, EmbedBudgetConfig
from campus_detector.core.errors import DetectorError
from campus_detector.embedding import embed_budget_for, media_time_s
from campus_shared.config import CameraConfig, Line

FAR = [0.2, 0.2, 0.25, 0.4]
NEAR = [0.85, 0.5, 0.9, 0.7]  # foot at x 0.875, near a line at x 0.9


LINE = ((0.9, 0.0), (0.9, 1.0))


def test_region_every_period() -> None:
    budget = EmbedBudget(EmbedBudgetConfig(every_s=0.4))  # 3 frames at 7 fps
    picked = [len(budget.select(f / 7.0, [FAR])) for f in range(1, 8)]
    assert picked == [1, 0, 0, 1, 0, 0, 1]


def test_near_a_handoff_line_every_frame() -> None:
    budget = EmbedBudget(EmbedBudgetConfig(every_s=0.7), handoff_lines=[LINE])
    picked = [budget.select(f / 7.0, [FAR, NEAR]).tolist() for f in range(1, 4)]
    assert picked == [[0, 1], [1], [1]]


def _pick_frames(budget: EmbedBudget, fps: float, seconds: float, box: list[float]) -> list[int]:
    return [i for i in range(round(seconds * fps)) if len(budget.select(media_time_s(i, fps), [box]))]


def test_the_default_camera_embeds_as_before_at_7_fps() -> None:
    """The shipped 0.7 s is the former 5 frames at 7 fps, the near-line 0.14 s the former every frame."""
    cfg = CameraConfig(
        camera_id="c", name="c", lines=(Line(name="h", start=LINE[0], end=LINE[1], handoff=True),)
    )
    assert _pick_frames(embed_budget_for(cfg), 7.0, 5.0, FAR) == list(range(0, 35, 5))
    assert _pick_frames(embed_budget_for(cfg), 7.0, 5.0, NEAR) == list(range(35))


@pytest.mark.parametrize("box", [FAR, NEAR])
def test_the_same_seconds_sample_alike_at_7_and_30_fps(box: list[float]) -> None:
    """One setting, two frame rates: a region is sampled at the first frame at least the period after its
    last sample, so the gaps are the period rounded up to a frame, and the samples per second agree."""
    period = 0.7 if box is FAR else NEAR_LINE_EVERY_S
    counts = {}
    for fps in (7.0, 30.0):
        budget = EmbedBudget(EmbedBudgetConfig(every_s=0.7), handoff_lines=[LINE])
        frames = _pick_frames(budget, fps, 14.0, box)
        gaps = np.diff(frames) / fps
        assert np.all(gaps >= period - 1e-9), (fps, gaps)
        assert np.all(gaps < period + 1.0 / fps), (fps, gaps)
        counts[fps] = len(frames)
    assert counts[7.0] == (20 if box is FAR else 98)
    assert counts[30.0] == (20 if box is FAR else 84)  # 0.7 s = 21 frames; 0.14 s -> every 5th (0.167 s)


def test_dropped_frames_count_in_the_index() -> None:
    """A live source's index counts the frames it dropped: the budget still waits 0.7 s of camera time."""
    budget = EmbedBudget(EmbedBudgetConfig(every_s=0.7))
    seen = [0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12]  # frames 4 and 5 were dropped
    picks = [i for i in seen if len(budget.select(media_time_s(i, 7.0), [FAR]))]
    assert picks == [0, 6, 11]


def test_a_new_run_starts_the_budget_afresh() -> None:
    budget = EmbedBudget(EmbedBudgetConfig(every_s=0.7))
    assert len(budget.select(media_time_s(40, 7.0), [FAR])) == 1
    assert len(budget.select(media_time_s(0, 7.0), [FAR])) == 1, "a file played again starts at frame 0"
    assert len(budget.select(media_time_s(1, 7.0), [FAR])) == 0
    with pytest.raises(ValueError, match="frame rate"):
        media_time_s(3, 0.0)


def test_cap_prefers_near_line_then_larger() -> None:
    cfg = EmbedBudgetConfig(max_per_frame=2, cell_norm=0.1)
    budget = EmbedBudget(cfg, handoff_lines=[((0.9, 0.0), (0.9, 1.0))])
    small = [0.5, 0.1, 0.52, 0.15]
    big = [0.3, 0.5, 0.4, 0.9]
    assert budget.select(1, [small, big, NEAR]).tolist() == [1, 2]


def test_border_boxes_skipped_and_empty_input() -> None:
    budget = EmbedBudget()
    assert budget.select(1, [[0.0, 0.1, 0.05, 0.3]]).tolist() == []
    assert budget.select(1, np.zeros((0, 4))).tolist() == []


def test_bad_config_rejected() -> None:
    with pytest.raises(DetectorError, match="embedding periods"):
        EmbedBudgetConfig(every_s=-0.1)
    with pytest.raises(DetectorError, match="embedding periods"):
        EmbedBudgetConfig(every_s=float("nan"))


def test_boxes_covered_by_another_are_skipped() -> None:
    budget = EmbedBudget(EmbedBudgetConfig(max_covered=0.25))
    a = [0.40, 0.2, 0.46, 0.5]
    b = [0.42, 0.2, 0.48, 0.5]  # two thirds of a's area inside b, and the other way round
    alone = [0.7, 0.2, 0.76, 0.5]
    assert budget.select(1, [a, b, alone]).tolist() == [2]
