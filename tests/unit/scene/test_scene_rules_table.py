"""Scenario tables for the scene rules: each row is a short story of boxes and the events it must give."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import pytest
from campus_shared.config import CameraConfig, HomographyCalibration, Line, PointPair, Zone
from campus_tracker.core.scene import SceneEngine, SceneParams, SceneStep, SceneTrack

W, H = 1000, 1000  # frame size in pixels: normalised = pixels / 1000
FPS = 10.0
BACKPACK = 24


def person(
    tid: int, foot_x: float, foot_y: float, *, width: float = 40.0, height: float = 120.0
) -> SceneTrack:
    """A person whose foot point is at (foot_x, foot_y) normalised."""
    x, y = foot_x * W, foot_y * H
    return SceneTrack(tid, 0, (x - width / 2, y - height, x + width / 2, y), 0.9)


def bag(tid: int, x0: float, y0: float, size: float = 20.0) -> SceneTrack:
    x, y = x0 * W, y0 * H
    return SceneTrack(tid, BACKPACK, (x, y, x + size, y + size), 0.8)


def run(
    config: CameraConfig,
    frames: Sequence[Sequence[SceneTrack]],
    ended: dict[int, Sequence[int]] | None = None,
    params: SceneParams | None = None,
) -> tuple[SceneEngine, list[SceneStep]]:
    engine = SceneEngine(config, (W, H), FPS, params)
    steps = [
        engine.step(f + 1, f / FPS, tracks, (ended or {}).get(f + 1, ())) for f, tracks in enumerate(frames)
    ]
    return engine, steps


def events(steps: Sequence[SceneStep], kind: str) -> list[tuple[int, int | None, str | None]]:
    """(frame, track, line direction or zone) of every event of one type."""
    return [
        (e.frame_index, e.track_id, e.direction if e.type == "line_crossed" else e.zone)
        for s in steps
        for e in s.events
        if e.type == kind
    ]


VERTICAL = Line(
    name="gate",
    start=(0.5, 0.0),
    end=(0.5, 1.0),
    directions={"left_to_right": "west", "right_to_left": "east"},
    min_travel_norm=0.02,
)
SQUARE = Zone(name="plaza", polygon=[(0.3, 0.3), (0.7, 0.3), (0.7, 0.7), (0.3, 0.7)], min_inside_s=0.2)


@dataclass(frozen=True)
class LineCase:
    name: str
    xs: tuple[float, ...]  # foot x per frame (y fixed at 0.5)
    expected: tuple[str, ...]  # direction names in order


# Looking from start (top) to end (bottom) of the vertical line, the right side is x < 0.5 (y down).
LINE_CASES = [
    LineCase("walk east across", (0.40, 0.45, 0.49, 0.51, 0.55, 0.60), ("east",)),
    LineCase("walk west across", (0.60, 0.55, 0.51, 0.49, 0.45, 0.40), ("west",)),
    LineCase(
        "jitter on the line counts nothing",
        (0.45, 0.495, 0.505, 0.495, 0.505, 0.49, 0.51, 0.495, 0.505),
        (),
    ),
    LineCase(
        "jitter while crossing counts once",
        (0.40, 0.495, 0.505, 0.495, 0.505, 0.495, 0.515, 0.505, 0.53, 0.60),
        ("east",),
    ),
    LineCase("cross and come back", (0.40, 0.45, 0.55, 0.60, 0.55, 0.45, 0.40), ("east", "west")),
    LineCase("touch the line and turn back", (0.40, 0.45, 0.51, 0.515, 0.45, 0.40), ()),
    LineCase("appear on the line, walk off", (0.50, 0.505, 0.53, 0.60), ()),
    LineCase("one big jump across", (0.30, 0.70), ("east",)),
    LineCase("stop exactly on the line, walk on", (0.40, 0.45, 0.50, 0.50, 0.55, 0.60), ("east",)),
    LineCase("stop exactly on the line, go back", (0.40, 0.45, 0.50, 0.50, 0.45, 0.40), ()),
]


@pytest.mark.parametrize("case", LINE_CASES, ids=lambda c: c.name)
def test_line_scenarios(case: LineCase) -> None:
    cfg = CameraConfig(camera_id="c", name="c", lines=(VERTICAL,))
    engine, steps = run(cfg, [[person(1, x, 0.5)] for x in case.xs])
    got = tuple(d for _, _, d in events(steps, "line_crossed") if d is not None)
    assert got == case.expected
    counts = engine.line_counts()["gate"]
    assert counts == {"west": case.expected.count("west"), "east": case.expected.count("east")}


def test_crossing_beyond_the_segment_does_not_count() -> None:
    short = Line(name="door", start=(0.5, 0.4), end=(0.5, 0.6), min_travel_norm=0.02)
    cfg = CameraConfig(camera_id="c", name="c", lines=(short,))
    below = [[person(1, x, 0.8)] for x in (0.3, 0.4, 0.6, 0.7)]  # passes below the segment's end
    through = [[person(2, x, 0.5)] for x in (0.3, 0.4, 0.6, 0.7)]
    _, steps = run(cfg, [*below, *through])
    assert [(t, d) for _, t, d in events(steps, "line_crossed")] == [(2, "out")]


def test_handoff_line_marks_exit_direction() -> None:
    line = VERTICAL.model_copy(update={"handoff": True, "exit_direction": "right_to_left"})
    cfg = CameraConfig(camera_id="c", name="c", lines=(line,))
    _, steps = run(cfg, [[person(1, x, 0.5), person(2, 1.0 - x, 0.5)] for x in (0.40, 0.45, 0.55, 0.60)])
    crossings = {e.track_id: e for s in steps for e in s.events if e.type == "line_crossed"}
    assert crossings[1].handoff
    assert crossings[1].is_exit is True
    assert crossings[1].direction == "east"
    assert crossings[2].handoff
    assert crossings[2].is_exit is False
    assert crossings[2].direction == "west"


@dataclass(frozen=True)
class ZoneCase:
    name: str
    path: tuple[tuple[float, float], ...]
    expected: tuple[tuple[str, int], ...]  # (event type, frame)


ZONE_CASES = [
    ZoneCase(
        "walk in and out",
        ((0.2, 0.5), (0.4, 0.5), (0.5, 0.5), (0.6, 0.5), (0.8, 0.5), (0.9, 0.5), (0.95, 0.5)),
        (("zone_entered", 4), ("zone_left", 7)),
    ),
    ZoneCase(
        "walking along the edge flickers but never enters",
        tuple((0.3 + 0.01 * i, 0.3 + (0.005 if i % 2 else -0.005)) for i in range(20)),
        (),
    ),
    ZoneCase(
        "two frames inside is too short",
        ((0.2, 0.5), (0.4, 0.5), (0.45, 0.5), (0.2, 0.5), (0.1, 0.5), (0.1, 0.5)),
        (),
    ),
    ZoneCase(
        "re-entering is a second visit",
        ((0.5, 0.5),) * 3 + ((0.9, 0.5),) * 3 + ((0.5, 0.5),) * 3,
        (("zone_entered", 3), ("zone_left", 6), ("zone_entered", 9)),
    ),
    ZoneCase(
        "a short step outside is not a leave",
        ((0.5, 0.5),) * 3 + ((0.9, 0.5),) * 2 + ((0.5, 0.5),) * 3,
        (("zone_entered", 3),),
    ),
]


@pytest.mark.parametrize("case", ZONE_CASES, ids=lambda c: c.name)
def test_zone_scenarios(case: ZoneCase) -> None:
    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    _, steps = run(cfg, [[person(1, x, y)] for x, y in case.path])
    got = tuple((e.type, e.frame_index) for s in steps for e in s.events if e.type.startswith("zone_"))
    assert got == case.expected


def test_dwell_time_runs_from_first_inside_frame_to_first_outside_frame() -> None:
    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    path = [(0.1, 0.5)] + [(0.5, 0.5)] * 10 + [(0.9, 0.5)] * 3  # inside frames 2..11, outside from 12
    _, steps = run(cfg, [[person(1, x, y)] for x, y in path])
    left = [e for s in steps for e in s.events if e.type == "zone_left"]
    assert len(left) == 1
    assert left[0].dwell_s == pytest.approx(1.0)  # 10 frames at 10 fps


def test_track_lost_inside_zone_stays_counted_until_it_ends() -> None:
    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    seen = [[person(1, 0.5, 0.5)]] * 4
    lost: list[list[SceneTrack]] = [[]] * 5  # the tracker holds the track but does not report it
    _, steps = run(cfg, [*seen, *lost, []], ended={10: [1]})
    for s in steps[3:9]:
        assert s.occupancy is None or s.occupancy[0].people == 1
    assert [e.type for s in steps[3:9] for e in s.events] == []
    final = steps[9]
    (left,) = [e for e in final.events if e.type == "zone_left"]
    assert left.reason == "track_ended"
    assert left.dwell_s == pytest.approx(0.3)  # first inside at frame 1 (0 s), last seen at frame 4 (0.3 s)
    assert final.occupancy is not None
    assert final.occupancy[0].people == 0


def test_new_track_takes_over_the_visit_of_a_lost_one() -> None:
    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    frames = [[person(1, 0.5, 0.5)]] * 4 + [[]] * 2 + [[person(2, 0.52, 0.5)]] * 4
    _, steps = run(cfg, frames, ended={12: [1]})
    evs = [e for s in steps for e in s.events]
    entered = [e for e in evs if e.type == "zone_entered"]
    assert [(e.track_id, e.continues) for e in entered] == [(1, None), (2, 1)]
    assert sum(e.is_new_visit for e in evs) == 1
    assert all(s.occupancy is None or s.occupancy[0].people <= 1 for s in steps)


def test_far_new_track_is_a_new_visit() -> None:
    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    frames = [[person(1, 0.35, 0.35)]] * 4 + [[]] * 2 + [[person(2, 0.65, 0.65)]] * 4
    _, steps = run(cfg, frames)
    assert sum(e.is_new_visit for s in steps for e in s.events) == 2


def test_bag_put_down_and_left() -> None:
    params = SceneParams(unattended_after_s=1.0)
    cfg = CameraConfig(camera_id="c", name="c")
    carry = [[person(1, 0.5 + 0.01 * i, 0.5), bag(7, 0.49 + 0.01 * i, 0.42)] for i in range(5)]
    put_down = [[person(1, 0.55, 0.5), bag(7, 0.54, 0.48)]]
    walk_away = [[person(1, 0.6 + 0.05 * i, 0.5), bag(7, 0.54, 0.48)] for i in range(15)]
    _, steps = run(cfg, [*carry, *put_down, *walk_away], params=params)
    assert steps[0].tracks[0].carried_class_ids == (BACKPACK,)
    assert steps[0].tracks[1].carried_by == 1
    raised = [e for s in steps for e in s.events if e.type == "object_unattended"]
    assert len(raised) == 1
    assert raised[0].track_id == 7
    assert raised[0].carried_by == 1
    assert raised[0].active is True
    assert raised[0].class_id == BACKPACK
    # The owner left the bag's neighbourhood a little after frame 6; the alarm comes about 1 s later.
    assert 14 <= raised[0].frame_index <= 20


def test_owner_back_clears_the_alarm_and_bag_without_owner_never_alarms() -> None:
    params = SceneParams(unattended_after_s=0.5)
    cfg = CameraConfig(camera_id="c", name="c")
    frames = (
        [[person(1, 0.5, 0.5), bag(7, 0.49, 0.44), bag(8, 0.1, 0.9)]] * 3
        + [[person(1, 0.9, 0.5), bag(7, 0.49, 0.44), bag(8, 0.1, 0.9)]] * 8
        + [[person(1, 0.5, 0.5), bag(7, 0.49, 0.44), bag(8, 0.1, 0.9)]] * 2
    )
    _, steps = run(cfg, frames, params=params)
    alarms = [(e.track_id, e.active) for s in steps for e in s.events if e.type == "object_unattended"]
    assert alarms == [(7, True), (7, False)]


def test_crowding_raised_and_cleared_by_capacity() -> None:
    zone = SQUARE.model_copy(update={"capacity": 2, "min_inside_s": 0.0})
    cfg = CameraConfig(camera_id="c", name="c", zones=(zone,))
    three = [person(1, 0.4, 0.5), person(2, 0.5, 0.5), person(3, 0.6, 0.5)]
    # Track 3 leaves the view after frame 3; the tracker ends it on frame 4 (a held track still counts).
    _, steps = run(cfg, [three[:2], three, three, three[:2], three[:2]], ended={4: [3]})
    crowd = [(e.frame_index, e.active, e.people) for s in steps for e in s.events if e.type == "crowding"]
    assert crowd == [(2, True, 3), (4, False, 2)]
    occ = steps[1].occupancy
    assert occ is not None
    assert occ[0].crowded
    assert occ[0].people == 3
    assert steps[2].occupancy is None  # unchanged, not repeated


def test_density_limit_uses_the_zone_area_on_the_map() -> None:
    # The unit image square maps to 10 m x 10 m, so the zone (0.4 x 0.4 of the image) is 16 m².
    cal = HomographyCalibration(
        pairs=[
            PointPair(image=(0.0, 0.0), map_m=(0.0, 0.0)),
            PointPair(image=(1.0, 0.0), map_m=(10.0, 0.0)),
            PointPair(image=(1.0, 1.0), map_m=(10.0, 10.0)),
            PointPair(image=(0.0, 1.0), map_m=(0.0, 10.0)),
        ]
    )
    zone = SQUARE.model_copy(update={"density_limit_ppm2": 0.1, "min_inside_s": 0.0})
    cfg = CameraConfig(camera_id="c", name="c", zones=(zone,), map_calibration=cal)
    people = [person(i, 0.35 + 0.05 * i, 0.5) for i in range(1, 4)]  # 3 / 16 m² > 0.1
    engine, steps = run(cfg, [people[:1], people])
    assert engine.zone_areas_m2[0] == pytest.approx(16.0)
    assert [e.active for s in steps for e in s.events if e.type == "crowding"] == [True]


def test_map_point_and_speed() -> None:
    cal = HomographyCalibration(
        pairs=[
            PointPair(image=(0.0, 0.0), map_m=(0.0, 0.0)),
            PointPair(image=(1.0, 0.0), map_m=(10.0, 0.0)),
            PointPair(image=(1.0, 1.0), map_m=(10.0, 10.0)),
            PointPair(image=(0.0, 1.0), map_m=(0.0, 10.0)),
        ]
    )
    cfg = CameraConfig(camera_id="c", name="c", map_calibration=cal)
    # 0.015 of the image per frame = 0.15 m per 0.1 s = 1.5 m/s.
    _, steps = run(cfg, [[person(1, 0.2 + 0.015 * i, 0.5)] for i in range(20)])
    first = steps[0].tracks[0]
    assert first.foot_map_m == pytest.approx((2.0, 5.0))
    assert first.speed_mps is None
    assert steps[-1].tracks[0].speed_mps == pytest.approx(1.5, rel=1e-6)


def test_remove_area_hides_tracks_from_zones_and_lines() -> None:
    cfg = CameraConfig.model_validate(
        {
            "camera_id": "c",
            "name": "c",
            "zones": [SQUARE.model_dump()],
            "lines": [VERTICAL.model_dump()],
            "remove_areas": [{"polygon": [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]}],
        }
    )
    _, steps = run(cfg, [[person(1, x, 0.5)] for x in (0.4, 0.45, 0.55, 0.6, 0.6, 0.6)])
    assert [e for s in steps for e in s.events] == []
    assert steps[0].tracks[0].removed


def test_inputs_are_not_mutated_and_errors_are_raised() -> None:
    from campus_tracker.core.scene import SceneError

    cfg = CameraConfig(camera_id="c", name="c", zones=(SQUARE,))
    engine = SceneEngine(cfg, (W, H), FPS)
    tracks = [person(1, 0.5, 0.5)]
    snapshot = list(tracks)
    engine.step(1, 0.0, tracks)
    assert tracks == snapshot
    with pytest.raises(SceneError, match="duplicate"):
        engine.step(2, 0.1, [person(1, 0.5, 0.5), person(1, 0.6, 0.5)])
    with pytest.raises(SceneError, match="time went back"):
        engine.step(3, -1.0, tracks)
    # A refused frame changes nothing: the next good frame is accepted and the track is still inside.
    for f in range(2, 5):
        step = engine.step(f, f / FPS, tracks)
    assert step.tracks[0].zones == ("plaza",)
    with pytest.raises(SceneError, match="positive"):
        SceneEngine(cfg, (0, H), FPS)
