"""The tracker's periodic one-line summary per camera (``campus_tracker.app.summary_line``)."""

from __future__ import annotations

from campus_shared.live_config import ConfigFollower
from campus_tracker.app import _Camera, summary_line
from campus_tracker.core.camera import CameraTracker

from tests.unit.tracker.test_tracker_frame_clock import CONFIG, detections


def test_summary_counts_since_the_last_line() -> None:
    cam = _Camera(ConfigFollower("cam1", CONFIG), CameraTracker("cam1", CONFIG, "tracker/test"))
    for run, first in (("run-a", 0), ("run-b", 0)):
        for i in range(first, first + 20):
            step = cam.tracker.process(detections(run, i, (i + (30 if run == "run-b" else 0)) / 10, 0.1))
            assert step is not None
            cam.events.update(e.type for e in step.events)
            cam.tracks_now = len(step.tracks)
    cam.tracker.process(detections("run-b", 5, 9.9, 0.1))  # an old frame of the current run: stale
    line = summary_line("cam1", cam, 60.0)
    assert line.startswith("cam1: 40 frames in 60 s (0.7 fps), 1 tracks now, 1 started,")
    assert "skipped 1 stale and 0 refused frames; 1 detector restarts; config revision" in line
    again = summary_line("cam1", cam, 60.0)
    assert again.startswith("cam1: 0 frames in 60 s (0.0 fps), 1 tracks now, 0 started,")
    assert "skipped 0 stale and 0 refused frames; 0 detector restarts" in again
