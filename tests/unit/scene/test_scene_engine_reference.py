"""The vectorised engine and the scalar reference rules count the same things on random walks."""

from __future__ import annotations

import numpy as np
from campus_shared.config import CameraConfig, Line, Zone
from campus_tools.scene_reference import count_paths
from campus_tracker.core.scene import SceneEngine, SceneParams, SceneTrack
from hypothesis import given, settings
from hypothesis import strategies as st

W, H = 800, 600
LINES = (
    Line(name="v", start=(0.5, 0.1), end=(0.5, 0.9), min_travel_norm=0.02),
    Line(name="diag", start=(0.1, 0.2), end=(0.8, 0.7), min_travel_norm=0.01),
    Line(name="short", start=(0.2, 0.5), end=(0.35, 0.5), min_travel_norm=0.0),
)
ZONES = (
    Zone(name="a", polygon=[(0.2, 0.2), (0.6, 0.25), (0.5, 0.6), (0.25, 0.5)], min_inside_s=0.1),
    Zone(name="b", polygon=[(0.5, 0.4), (0.9, 0.4), (0.9, 0.9)], min_inside_s=0.3),
    Zone(
        name="c",
        polygon=[(0.1, 0.6), (0.4, 0.6), (0.4, 0.95), (0.1, 0.95)],
        anchor="center",
        min_inside_s=0.0,
    ),
)
CONFIG = CameraConfig(camera_id="c", name="c", lines=LINES, zones=ZONES)
BOX_W, BOX_H = 30.0, 90.0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 8), st.integers(5, 60))
def test_engine_counts_equal_reference_counts(seed: int, n_tracks: int, n_frames: int) -> None:
    rng = np.random.default_rng(seed)
    start = rng.uniform(0.0, 1.0, size=(n_tracks, 2))
    steps = rng.normal(0.0, 0.03, size=(n_frames, n_tracks, 2))
    feet = np.clip(start[None] + np.cumsum(steps, axis=0), 0.0, 1.0)  # (F, N, 2) normalised
    visible = rng.uniform(size=(n_frames, n_tracks)) > 0.15  # tracks sometimes missing (lost)
    # Hand-over off: the reference has no notion of broken tracks.
    engine = SceneEngine(CONFIG, (W, H), 10.0, SceneParams(stitch_s=0.0))
    visits = {z.name: 0 for z in ZONES}
    paths: list[list[tuple[float, float]]] = [[] for _ in range(n_tracks)]
    centers: list[list[tuple[float, float]]] = [[] for _ in range(n_tracks)]
    times: list[list[float]] = [[] for _ in range(n_tracks)]
    for f in range(n_frames):
        tracks = []
        for i in np.flatnonzero(visible[f]):
            fx, fy = feet[f, i, 0] * W, feet[f, i, 1] * H
            box = (fx - BOX_W / 2, fy - BOX_H, fx + BOX_W / 2, fy)
            tracks.append(SceneTrack(int(i) + 1, 0, box))
            paths[i].append((fx / W, fy / H))
            centers[i].append((fx / W, (fy - BOX_H / 2) / H))
            times[i].append(f / 10.0)
        step = engine.step(f + 1, f / 10.0, tracks)
        for e in step.events:
            if e.is_new_visit and e.zone is not None:
                visits[e.zone] += 1
    expected = count_paths(CONFIG, paths, centers, times)
    assert engine.line_counts() == expected.line_counts
    assert visits == expected.zone_visits
