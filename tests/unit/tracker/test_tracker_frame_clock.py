"""The camera's frame order across detector runs (``core.frame_clock``) and a restart in CameraTracker."""

from __future__ import annotations

import datetime as dt

from campus_shared.config import CameraConfig
from campus_shared.schemas.v1 import Detection, DetectionsMessage, EventMessage
from campus_tracker.core.camera import CameraTracker
from campus_tracker.core.frame_clock import RETIRED_RUNS_KEPT, FrameClock
from hypothesis import given, settings
from hypothesis import strategies as st

T0 = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)


def at(seconds: float) -> dt.datetime:
    return T0 + dt.timedelta(seconds=seconds)


def test_frames_of_one_run_keep_todays_numbers_and_times() -> None:
    clock = FrameClock()
    times = [clock.advance(i, "a", at(i / 10), 10.0) for i in range(5)]
    assert [(t.frame, t.t_s) for t in times if t] == [(i, i / 10) for i in range(5)]
    assert clock.advance(3, "a", at(0.3), 10.0) is None, "an older frame of the same run is stale"
    assert clock.advance(4, "a", at(0.4), 10.0) is None, "so is a repeated one"
    assert (clock.stale_frames, clock.restarts) == (2, 0)


def test_a_new_run_restarts_the_frame_order_and_the_clock_goes_on() -> None:
    clock = FrameClock()
    for i in range(50):
        clock.advance(i, "a", at(i / 10), 10.0)
    # the detector crashed at frame 49 (t 4.9 s) and came back 3 s later, numbering from 0 again
    first = clock.advance(0, "b", at(4.9 + 3.0), 10.0)
    assert first is not None, "the new run's first frame is taken"
    assert first.new_run
    assert (first.previous_run, first.previous_frame_index) == ("a", 49)
    assert first.frame == 50, "the tracker's own frame number goes on"
    assert abs(first.t_s - 7.9) < 1e-9, "scene time goes on by the capture-time gap"
    second = clock.advance(1, "b", at(8.0), 10.0)
    assert second is not None
    assert not second.new_run
    assert (second.frame, round(second.t_s, 9)) == (51, 8.0)
    assert (clock.stale_frames, clock.restarts) == (0, 1)
    # a late frame of the replaced run is stale, not another restart
    assert clock.advance(50, "a", at(5.0), 10.0) is None
    assert (clock.stale_frames, clock.restarts) == (1, 1)


def test_a_new_run_with_a_capture_clock_behind_still_moves_forward() -> None:
    clock = FrameClock()
    for i in range(10):
        clock.advance(i, "a", at(i / 10), 10.0)
    first = clock.advance(0, "b", at(-100.0), 10.0)  # a box whose wall clock jumped back
    assert first is not None
    assert first.t_s == 0.9 + 0.1, "at least one frame period after the last frame"


def test_frames_without_a_run_id_are_one_run_as_before() -> None:
    clock = FrameClock()
    for i in range(10):
        clock.advance(i, None, at(i / 10), 10.0)
    assert clock.advance(0, None, at(5.0), 10.0) is None
    assert (clock.stale_frames, clock.restarts) == (1, 0)
    # a detector that starts sending run ids is a new run
    assert clock.advance(0, "new", at(5.0), 10.0) is not None
    assert clock.restarts == 1


def test_retired_runs_are_remembered_up_to_a_bound() -> None:
    clock = FrameClock()
    runs = [f"r{i}" for i in range(RETIRED_RUNS_KEPT + 2)]
    for n, run in enumerate(runs):
        assert clock.advance(0, run, at(n), 10.0) is not None
    assert clock.restarts == len(runs) - 1
    assert clock.advance(5, runs[-2], at(99), 10.0) is None, "a recent retired run is stale"
    assert clock.advance(5, runs[0], at(99), 10.0) is not None, "one forgotten long ago is a new run again"


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["a", "b", "c", None]),
            st.integers(0, 200),
            st.floats(-50.0, 50.0),
            st.sampled_from([5.0, 7.0, 10.0, 30.0]),
        ),
        max_size=60,
    )
)
def test_time_and_frames_never_go_back(frames: list[tuple[str | None, int, float, float]]) -> None:
    """Whatever the runs, indices, capture times and rates: accepted frames' times and numbers increase."""
    clock = FrameClock()
    last_t, last_frame = -1.0, -1
    for run, index, seconds, fps in frames:
        got = clock.advance(index, run, at(seconds), fps)
        if got is None:
            continue
        assert got.t_s >= last_t
        assert got.frame > last_frame
        last_t, last_frame = got.t_s, got.frame


CONFIG = CameraConfig.model_validate(
    {
        "camera_id": "cam1",
        "name": "Gate",
        "zones": [{"name": "east", "polygon": [[0.6, 0.0], [1.0, 0.0], [1.0, 1.0], [0.6, 1.0]]}],
        "lines": [
            {
                "name": "gate",
                "start": [0.5, 1.0],
                "end": [0.5, 0.0],
                "directions": {"left_to_right": "eastbound", "right_to_left": "westbound"},
            }
        ],
    }
)


def detections(run: str, index: int, t_s: float, x: float | None) -> DetectionsMessage:
    """One frame with a person whose box starts at ``x`` (None: nobody)."""
    boxes = () if x is None else (Detection(box_xyxy_norm=(x, 0.4, x + 0.06, 0.6), score=0.9, class_id=0),)
    return DetectionsMessage(
        camera_id="cam1",
        seq=index,
        captured_at=at(t_s),
        producer="detector/test",
        frame_index=index,
        run_id=run,
        frame_size_px=(800, 600),
        source_fps=10.0,
        detections=boxes,
    )


def test_a_detector_restart_mid_walk_is_tracked_from_its_first_frame() -> None:
    """A person walks up to the line, the detector restarts (frames from 0 again, a second later), and the
    person walks on across the line into the zone: the new run's first frame is tracked, nothing is stale,
    the crossing counts once and the zone visit's dwell is measured on a clock that went on."""
    cam = CameraTracker("cam1", CONFIG, "tracker/test")
    events: list[EventMessage] = []
    for i in range(35):  # foot x 0.13 .. 0.47: up to the line at 0.5
        step = cam.process(detections("run-a", i, i / 10, 0.1 + 0.01 * i))
        assert step is not None
        events.extend(step.events)
    restart_t = 3.4 + 1.0
    first = None
    for i in range(60):  # foot x 0.48 .. 0.96: across the line, into the zone (x >= 0.6) at frame 12
        step = cam.process(detections("run-b", i, restart_t + i / 10, min(0.45 + 0.01 * i, 0.93)))
        assert step is not None, f"frame {i} of the new run was skipped"
        first = first or step
        events.extend(step.events)
    assert first is not None
    assert first.new_run is not None
    assert first.frame_index == 0, "tracks carry the detector's frame number"
    assert [t.track_id for t in first.tracks if t.class_id == 0] == [1], "the same person, the same track"
    assert (cam.stale_frames, cam.detector_restarts) == (0, 1)
    crossings = [e for e in events if e.type == "line_crossed"]
    assert len(crossings) == 1
    assert (crossings[0].direction, crossings[0].track_id) == ("eastbound", 1)
    # the foot passes 0.5 + min_travel_norm at frame 3 of run b; the filtered box may lag it by a frame
    assert crossings[0].frame_index in (3, 4), "the crossing carries the new run's frame number"
    # the person vanishes: the track ends and leaves the zone after a dwell of frames 12 .. 59 of run b
    for i in range(60, 200):
        step = cam.process(detections("run-b", i, restart_t + i / 10, None))
        assert step is not None
        events.extend(step.events)
    left = [e for e in events if e.type == "zone_left"]
    assert len(left) == 1
    assert left[0].dwell_s is not None
    assert 4.0 <= left[0].dwell_s <= 5.5, left[0]
