"""Zone hysteresis in seconds (``Zone.min_inside_s``): one value behaves alike at 7 and 30 fps, the default is
the former 3 frames at 7 fps, and the scalar reference rules agree with the engine's."""

from __future__ import annotations

import numpy as np
import pytest
from campus_shared.config import Zone
from campus_tools.scene_reference import zone_visits
from campus_tracker.core.scene.zones import ZoneRules

LEFT_HALF = [(0.0, 0.0), (0.5, 0.0), (0.5, 1.0), (0.0, 1.0)]


def _flips(zone: Zone, fps: float, inside: list[bool]) -> list[tuple[int, bool]]:
    """(frame, entered) of every confirmed flip of one track seen on every frame with these raw answers."""
    rules = ZoneRules([zone])
    rules.add_rows(1)
    out = []
    for i, raw in enumerate(inside):
        out += [(i, tr.entered) for tr in rules.update(np.array([0]), np.array([[raw]]), i / fps)]
    return out


def test_the_default_is_three_frames_at_7_fps() -> None:
    zone = Zone(name="z", polygon=LEFT_HALF)
    assert zone.min_inside_s == 0.25
    walk = [True] * 10 + [False] * 10
    assert _flips(zone, 7.0, walk) == [(2, True), (12, False)]  # the third frame inside, the third outside


@pytest.mark.parametrize("seconds", [0.0, 0.25, 0.8, 2.0])
def test_the_same_seconds_flip_alike_at_7_and_30_fps(seconds: float) -> None:
    """Inside for 4 s, then outside: at both rates the flips come at the first frame at least ``seconds``
    after the streak's first frame (so within one frame period of each other)."""
    zone = Zone(name="z", polygon=LEFT_HALF, min_inside_s=seconds)
    times = {}
    for fps in (7.0, 30.0):
        n = round(4.0 * fps)
        flips = _flips(zone, fps, [True] * n + [False] * n)
        assert [entered for _, entered in flips] == [True, False]
        enter_s, leave_s = flips[0][0] / fps, flips[1][0] / fps - 4.0
        for delay in (enter_s, leave_s):
            assert seconds - 1e-9 <= delay < seconds + 1.0 / fps
        times[fps] = (enter_s, leave_s)
    assert times[7.0] == pytest.approx(times[30.0], abs=1.0 / 7.0)


def test_a_short_visit_is_not_counted_at_either_rate() -> None:
    """A step inside shorter than the hysteresis counts at neither rate; one longer counts at both."""
    zone = Zone(name="z", polygon=LEFT_HALF, min_inside_s=0.5)
    for fps in (7.0, 30.0):
        short = [False] * 5 + [True] * round(0.4 * fps) + [False] * 20
        long = [False] * 5 + [True] * round(0.7 * fps) + [False] * 20
        assert _flips(zone, fps, short) == []
        assert [e for _, e in _flips(zone, fps, long)] == [True, False]


def test_frames_a_track_is_not_seen_in_do_not_break_the_streak() -> None:
    """Seen inside at 0 s and 0.3 s, not seen between: the streak spans 0.3 s (the engine's time runs on)."""
    zone = Zone(name="z", polygon=LEFT_HALF, min_inside_s=0.25)
    rules = ZoneRules([zone])
    rules.add_rows(1)
    row, inside = np.array([0]), np.array([[True]])
    assert rules.update(row, inside, 0.0) == []
    assert [tr.entered for tr in rules.update(row, inside, 0.3)] == [True]


@pytest.mark.parametrize("fps", [7.0, 30.0])
def test_the_reference_rules_agree_with_the_engine(fps: float) -> None:
    rng = np.random.default_rng(7)
    zone = Zone(name="z", polygon=LEFT_HALF, min_inside_s=0.3)
    xs = 0.5 + 0.1 * np.sin(np.arange(400) / 9.0) + rng.normal(0.0, 0.05, size=400)  # in and out, jittery
    seen = rng.uniform(size=400) > 0.2  # the track is missed on some frames
    frames = np.flatnonzero(seen)
    path = [(float(xs[i]), 0.5) for i in frames]
    times = [float(i) / fps for i in frames]
    rules = ZoneRules([zone])
    rules.add_rows(1)
    entered = 0
    for p, t in zip(path, times, strict=True):
        raw = np.array([[p[0] < 0.5]])
        entered += sum(tr.entered for tr in rules.update(np.array([0]), raw, t))
    assert entered > 3, "the walk crosses the zone's edge often enough to test the hysteresis"
    assert zone_visits(path, times, zone) == entered
