"""ByteTracker scenario tables: ids through crossings, occlusions, low scores, births, camera motion."""

from __future__ import annotations

import dataclasses

import numpy as np
import numpy.typing as npt
import pytest
from campus_tracker.core import (
    ByteTracker,
    IdAllocator,
    TrackerConfig,
    TrackerConfigError,
    TrackerInputError,
    TrackerStep,
)

FloatArray = npt.NDArray[np.float64]
FPS = 10.0  # frames per second of the synthetic streams: the default 2 s buffer is 20 frames


def box(cx: float, cy: float, w: float = 40.0, h: float = 100.0) -> list[float]:
    return [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]


def run(
    frames: list[list[tuple[list[float], float]]],
    config: TrackerConfig | None = None,
    warps: list[FloatArray | None] | None = None,
    frame_wh: tuple[int, int] | None = (1920, 1080),
) -> list[TrackerStep]:
    tracker = ByteTracker(config or TrackerConfig(), FPS)
    steps = []
    for k, dets in enumerate(frames):
        boxes = np.array([d[0] for d in dets], dtype=np.float64).reshape(-1, 4)
        scores = np.array([d[1] for d in dets], dtype=np.float64)
        steps.append(
            tracker.update(boxes, scores, warp=None if warps is None else warps[k], frame_wh=frame_wh)
        )
    return steps


def id_of_det(step: TrackerStep, det: int) -> int | None:
    hit = np.flatnonzero(step.det_indices == det)
    return int(step.track_ids[hit[0]]) if hit.size else None


def test_single_walker_keeps_one_id_and_starts_on_first_frame() -> None:
    steps = run([[(box(100 + 5 * t, 200), 0.9)] for t in range(30)])
    assert steps[0].started_ids == (1,)
    assert all(s.track_ids.tolist() == [1] for s in steps)
    assert all(s.ended_ids == () for s in steps)
    assert steps[-1].hits.tolist() == [30]
    assert steps[-1].ages.tolist() == [29]


def test_crossing_people_keep_their_ids() -> None:
    frames = []
    for t in range(40):
        a = (box(100 + 8 * t, 200), 0.9)
        b = (box(420 - 8 * t, 230), 0.9)
        frames.append([a, b] if t % 2 == 0 else [b, a])  # detector order changes from frame to frame
    steps = run(frames)
    ids_a = {id_of_det(s, 0 if t % 2 == 0 else 1) for t, s in enumerate(steps)}
    ids_b = {id_of_det(s, 1 if t % 2 == 0 else 0) for t, s in enumerate(steps)}
    assert len(ids_a) == 1
    assert len(ids_b) == 1
    assert ids_a != ids_b


@pytest.mark.parametrize(
    ("gap_frames", "same_id"),
    [
        (5, True),  # short occlusion: recovered with its id
        (15, True),  # still inside the 20-frame buffer
        (30, False),  # beyond the buffer: a new person
    ],
)
def test_occlusion_then_recovery(gap_frames: int, same_id: bool) -> None:
    frames: list[list[tuple[list[float], float]]] = []
    for t in range(10 + gap_frames + 10):
        visible = t < 10 or t >= 10 + gap_frames
        frames.append([(box(100 + 4 * t, 200), 0.9)] if visible else [])
    steps = run(frames)
    first_id = int(steps[0].track_ids[0])
    back = steps[10 + gap_frames + 1]  # the second frame after reappearing (a new track needs two)
    assert len(back) == 1
    assert (int(back.track_ids[0]) == first_id) is same_id
    ended = [i for s in steps for i in s.ended_ids]
    assert ended == ([] if same_id else [first_id])


def test_ended_id_is_reported_once_when_the_buffer_runs_out() -> None:
    steps = run([[(box(100, 200), 0.9)]] * 5 + [[]] * 40)
    buffer_frames = TrackerConfig().max_frames_lost(FPS)
    ends = [(k, s.ended_ids) for k, s in enumerate(steps) if s.ended_ids]
    assert ends == [(4 + buffer_frames + 1, (1,))]


@pytest.mark.parametrize(
    ("score", "kept"),
    [
        (0.3, True),  # a low-score detection (between low and high thresholds) keeps the track alive
        (0.01, False),  # below the low threshold (0.05): ignored, so the track is lost
    ],
)
def test_low_score_detection_keeps_track_alive(score: float, kept: bool) -> None:
    frames = [[(box(100 + 3 * t, 200), 0.9)] for t in range(5)]
    frames += [[(box(100 + 3 * t, 200), score)] for t in range(5, 10)]
    steps = run(frames)
    for s in steps[5:]:
        assert (s.track_ids.tolist() == [1]) is kept
        if kept:
            assert s.det_indices.tolist() == [0]
            assert s.scores.tolist() == [score]


@pytest.mark.parametrize(
    ("score", "reported_from"),
    [
        (0.65, None),  # above track_high_thresh (0.6), below new_track_thresh (0.7): never starts a track
        (0.8, 3),  # starts a tentative track on frame 2, confirmed (reported) on its second frame
    ],
)
def test_new_track_threshold(score: float, reported_from: int | None) -> None:
    frames = [[(box(100, 200), 0.9)] for _ in range(2)]
    frames += [[(box(100, 200), 0.9), (box(400, 200), score)] for _ in range(6)]
    steps = run(frames)
    newcomer = [k for k, s in enumerate(steps) if any(i != 1 for i in s.track_ids.tolist())]
    if reported_from is None:
        assert newcomer == []
    else:
        assert newcomer[0] == reported_from
        assert steps[reported_from].started_ids == (2,)


def test_unconfirmed_single_frame_detection_is_never_reported() -> None:
    steps = run(
        [[(box(100, 200), 0.9)]] * 3
        + [[(box(100, 200), 0.9), (box(500, 300), 0.95)]]
        + [[(box(100, 200), 0.9)]] * 3
    )
    assert all(s.track_ids.tolist() == [1] for s in steps)


def test_ids_are_never_reused_and_unique_per_frame() -> None:
    rng = np.random.default_rng(7)
    people = [
        (int(rng.integers(0, 150)), int(rng.integers(3, 40)), float(rng.uniform(0, 1500))) for _ in range(40)
    ]
    frames = []
    for t in range(200):
        dets = [
            (box(x0 + 2 * (t - start), 300), 0.9) for start, life, x0 in people if start <= t < start + life
        ]
        frames.append(dets)
    steps = run(frames)
    ended: set[int] = set()
    seen: set[int] = set()
    for s in steps:
        ids = s.track_ids.tolist()
        assert len(ids) == len(set(ids))
        assert not (set(ids) & ended)  # an ended id never comes back
        assert not (set(s.started_ids) & seen)  # a started id is new
        seen.update(ids)
        ended.update(s.ended_ids)


def test_warp_moves_predictions() -> None:
    # a standing person while the camera pans: the image moves 60 px per frame (more than a box width)
    frames = [[(box(600 - 60 * t, 300), 0.9)] for t in range(8)]
    shift = np.array([[1.0, 0.0, -60.0], [0.0, 1.0, 0.0]])
    with_warp = run(frames, warps=[None] + [shift] * 7)
    without = run(frames)
    assert [s.track_ids.tolist() for s in with_warp] == [[1]] * 8
    # without the warp the prediction stays behind: the track is lost after its first frame
    assert [s.track_ids.tolist() for s in without][1:] == [[]] * 7


def _panning_row(speed_px: float) -> list[list[tuple[list[float], float]]]:
    """Six people standing in a row, 60 px apart; from frame 6 the camera pans at ``speed_px`` per frame."""
    frames, offset = [], 0.0
    for t in range(25):
        if t >= 6:
            offset += speed_px
        frames.append([(box(1500 + 60 * k - offset, 300), 0.9) for k in range(6)])
    return frames


def _ids_per_person(steps: list[TrackerStep], people: int) -> list[set[int | None]]:
    return [{id_of_det(s, k) for s in steps[2:]} for k in range(people)]


def test_motion_compensation_follows_a_pan_from_the_detections_alone() -> None:
    # a sudden 30 px/frame pan: the constant-velocity prediction lags, and without an image-based warp the
    # tracks break; the median residual of the matched tracks recovers the pan and every person keeps one id
    frames = _panning_row(30.0)
    with_mc = _ids_per_person(run(frames, TrackerConfig(motion_compensation=True)), 6)
    without = _ids_per_person(run(frames, TrackerConfig(motion_compensation=False)), 6)
    assert all(len(ids) == 1 and None not in ids for ids in with_mc)
    assert sum(len(ids) for ids in without) > 6
    # a slow pan is followed either way, and the result is the same
    slow = _panning_row(10.0)
    assert _ids_per_person(run(slow, TrackerConfig(motion_compensation=True)), 6) == _ids_per_person(
        run(slow), 6
    )


def test_motion_compensation_is_on_by_default_and_validated() -> None:
    assert TrackerConfig().motion_compensation is True  # chosen by the held-out protocol (field doc)
    with pytest.raises(TrackerConfigError, match="motion_min_pairs"):
        TrackerConfig(motion_min_pairs=0.0)


def test_camera_allocators_are_independent() -> None:
    cfg = TrackerConfig()
    a = ByteTracker(cfg, FPS, ids=IdAllocator())
    b = ByteTracker(cfg, FPS, ids=IdAllocator(first_id=100))
    sa = a.update(np.array([box(100, 200)]), np.array([0.9]))
    sb = b.update(np.array([box(100, 200)]), np.array([0.9]))
    assert sa.track_ids.tolist() == [1]
    assert sb.track_ids.tolist() == [100]


def test_inputs_are_not_mutated_and_results_are_read_only() -> None:
    tracker = ByteTracker(TrackerConfig(), FPS)
    boxes = np.array([box(100, 200), box(300, 200)])
    scores = np.array([0.9, 0.3])
    b0, s0 = boxes.copy(), scores.copy()
    for _ in range(3):
        step = tracker.update(boxes, scores, warp=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    np.testing.assert_array_equal(boxes, b0)
    np.testing.assert_array_equal(scores, s0)
    with pytest.raises(ValueError, match="read-only"):
        step.boxes_xyxy[0, 0] = 1.0


def test_output_box_choices() -> None:
    frames = [[(box(100 + 5 * t, 200), 0.9)] for t in range(5)]
    det = run(frames, TrackerConfig(output_box="detection"))
    kal = run(frames, TrackerConfig(output_box="kalman"))
    np.testing.assert_allclose(det[-1].boxes_xyxy[0], box(120, 200))
    assert np.abs(kal[-1].boxes_xyxy[0] - np.array(box(120, 200))).max() < 3.0


def test_shape_filters_hide_wide_and_tiny_boxes() -> None:
    frames = [[(box(100, 200, w=300, h=100), 0.9), (box(400, 200, w=2, h=3), 0.9)]] * 3
    steps = run(frames, TrackerConfig(min_box_frac=0.0005))
    assert all(len(s) == 0 for s in steps)


def test_min_box_frac_is_relative_to_the_frame() -> None:
    # a 20x50 px person: 0.0005 of a 1920x1080 frame is 1037 px^2 (dropped); of a 640x480 frame, 154 px^2
    frames = [[(box(300, 200, w=20, h=50), 0.9)]] * 3
    cfg = TrackerConfig(min_box_frac=0.0005)
    assert all(len(s) == 0 for s in run(frames, cfg, frame_wh=(1920, 1080)))
    assert all(s.track_ids.tolist() == [1] for s in run(frames, cfg, frame_wh=(640, 480)))
    # without the frame size no box is dropped for its size
    assert all(len(s) == 1 for s in run(frames, cfg, frame_wh=None))
    with pytest.raises(TrackerConfigError, match="min_box_frac"):
        TrackerConfig(min_box_frac=1.5)


def test_tracks_view_matches_arrays() -> None:
    steps = run([[(box(100 + 5 * t, 200), 0.9)] for t in range(3)])
    (tr,) = steps[-1].tracks()
    assert tr.track_id == 1
    assert tr.det_index == 0
    assert tr.hits == 3
    assert tr.box_xyxy == tuple(steps[-1].boxes_xyxy[0].tolist())


def test_embeddings_hook_accepts_embeddings_and_checks_dimensions() -> None:
    tracker = ByteTracker(TrackerConfig(appearance_weight=0.5), FPS)
    emb = np.array([[1.0, 0.0, 0.0]])
    for t in range(3):
        step = tracker.update(np.array([box(100 + 5 * t, 200)]), np.array([0.9]), embeddings=emb)
    assert step.track_ids.tolist() == [1]
    with pytest.raises(TrackerInputError, match="dimension"):
        tracker.update(np.array([box(100, 200)]), np.array([0.9]), embeddings=np.ones((1, 4)))


def _handover_ids(config: TrackerConfig, second: npt.NDArray[np.float64]) -> tuple[int, set[int]]:
    """Person A walks right for 10 frames (embedding ``e_a``); then A is gone and a detection with
    embedding ``second`` continues exactly where A's box was going (someone stepping into A's place).
    Returns A's id and the ids the second detection got."""
    tracker = ByteTracker(config, FPS)
    e_a = np.array([[1.0, 0.0, 0.0, 0.0]])
    for t in range(10):
        step = tracker.update(np.array([box(100 + 5 * t, 200)]), np.array([0.9]), embeddings=e_a)
    a_id = int(step.track_ids[0])
    later: set[int] = set()
    for t in range(10, 20):
        step = tracker.update(np.array([box(100 + 5 * t, 200)]), np.array([0.9]), embeddings=second[None, :])
        later |= set(step.track_ids.tolist())
    return a_id, later


@pytest.mark.parametrize(
    ("veto", "second", "takes_over"),
    [
        (0.2, [0.0, 1.0, 0.0, 0.0], False),  # someone else (cosine 0): never gets A's id
        (1.0, [0.0, 1.0, 0.0, 0.0], True),  # veto off: IoU alone hands A's track over
        (0.2, [0.9, 0.436, 0.0, 0.0], True),  # the same person, a little changed (cosine 0.9): kept
        (0.2, [0.0, 0.0, 0.0, 0.0], True),  # no embedding for the detection: the veto cannot act
    ],
)
def test_appearance_veto_stops_a_track_changing_hands(
    veto: float, second: list[float], takes_over: bool
) -> None:
    a_id, later = _handover_ids(TrackerConfig(appearance_veto_thresh=veto), np.array(second))
    assert later, "the second detection is tracked"
    assert (a_id in later) is takes_over
    if not takes_over:
        assert len(later) == 1  # one new track, no flip-flop between the two ids


def test_appearance_veto_is_on_by_default_and_needs_embeddings() -> None:
    assert TrackerConfig().appearance_veto_thresh < 1.0
    assert TrackerConfig().uses_embeddings
    assert not TrackerConfig(appearance_veto_thresh=1.0).uses_embeddings
    assert TrackerConfig(appearance_veto_thresh=1.0, appearance_weight=0.5).uses_embeddings
    with pytest.raises(TrackerConfigError, match="appearance_veto_thresh"):
        TrackerConfig(appearance_veto_thresh=1.5)


@pytest.mark.parametrize(
    ("boxes", "scores", "kwargs", "message"),
    [
        (np.zeros((2, 3)), np.zeros(2), {}, "boxes_xyxy"),
        (np.zeros((2, 4)), np.zeros(3), {}, "scores"),
        (np.zeros((1, 4)), np.zeros(1), {"warp": np.eye(3)}, "warp"),
        (np.zeros((1, 4)), np.zeros(1), {"embeddings": np.zeros((2, 8))}, "embeddings"),
        (np.array([[0.0, 0.0, np.nan, 1.0]]), np.ones(1), {}, "NaN"),
        (np.zeros((1, 4)), np.array([np.inf]), {}, "NaN"),
    ],
)
def test_bad_inputs_raise(
    boxes: FloatArray, scores: FloatArray, kwargs: dict[str, FloatArray], message: str
) -> None:
    tracker = ByteTracker(TrackerConfig(), FPS)
    with pytest.raises(TrackerInputError, match=message):
        tracker.update(boxes, scores, warp=kwargs.get("warp"), embeddings=kwargs.get("embeddings"))


def test_empty_frames_are_fine() -> None:
    steps = run([[], [], [(box(100, 200), 0.9)], []])
    assert [len(s) for s in steps] == [0, 0, 0, 0]


def test_config_from_mapping_rejects_unknown_fields_by_name() -> None:
    with pytest.raises(TrackerConfigError, match="track_hihg_thresh"):
        TrackerConfig.from_mapping({"track_hihg_thresh": 0.5})
    with pytest.raises(TrackerConfigError, match="track_buffer_s"):
        TrackerConfig.from_mapping({"track_buffer_s": "long"})
    with pytest.raises(TrackerConfigError, match="track_low_thresh"):
        TrackerConfig(track_low_thresh=0.9, track_high_thresh=0.5)
    cfg = TrackerConfig.from_mapping({"track_buffer_s": 3, "fuse_score": False})
    assert cfg.track_buffer_s == 3.0
    assert cfg.fuse_score is False
    assert cfg.max_frames_lost(30.0) == 90
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.track_buffer_s = 1.0  # type: ignore[misc]


def test_config_field_names_are_stable() -> None:
    # The shared CameraConfig carries a twin with these names: renaming one is a breaking change.
    assert TrackerConfig.field_names()[:7] == (
        "track_high_thresh",
        "track_low_thresh",
        "new_track_thresh",
        "match_thresh",
        "low_match_thresh",
        "unconfirmed_match_thresh",
        "track_buffer_s",
    )
    assert {"aspect_ratio_thresh", "min_box_frac", "fuse_score", "appearance_weight", "ema_alpha"} <= set(
        TrackerConfig.field_names()
    )


def test_kalman_noise_scales_with_the_time_between_frames() -> None:
    base = TrackerConfig(kalman_fps_scaling=0.0)
    assert base.kalman_std_weights(7.5) == (base.std_weight_position, base.std_weight_velocity)
    linear = TrackerConfig(kalman_fps_scaling=1.0)
    assert linear.kalman_std_weights(30.0) == pytest.approx(
        (linear.std_weight_position, linear.std_weight_velocity)
    )
    assert linear.kalman_std_weights(7.5) == pytest.approx(
        (4 * linear.std_weight_position, 4 * linear.std_weight_velocity)
    )
    assert TrackerConfig(kalman_fps_scaling=0.5).kalman_std_weights(7.5)[1] == pytest.approx(
        2 * linear.std_weight_velocity
    )
    with pytest.raises(TrackerConfigError, match="kalman_fps_scaling"):
        TrackerConfig(kalman_fps_scaling=-1.0)


@pytest.mark.parametrize("rows", [1, 2, 3, 6, 11])
def test_column_medians_are_numpys(rows: int) -> None:
    from campus_tracker.core.bytetrack import _column_medians

    values = np.random.default_rng(rows).normal(size=(rows, 2)) * 40.0
    assert np.array_equal(_column_medians(values), np.median(values, axis=0))


def _stop_behind_occluder(gap_frames: int) -> list[list[tuple[list[float], float]]]:
    """A walker at 4 px/frame vanishes for ``gap_frames`` and re-appears where it vanished (it stopped behind
    the occluder), while the constant-velocity prediction walked on about 4 px per frame lost."""
    frames: list[list[tuple[list[float], float]]] = [[(box(100 + 4 * t, 200), 0.9)] for t in range(10)]
    frames += [[] for _ in range(gap_frames)]
    frames += [[(box(136, 200), 0.9)] for _ in range(5)]
    return frames


def test_buffered_iou_recovers_a_lost_track_beside_its_prediction() -> None:
    frames = _stop_behind_occluder(10)  # 1 s lost at 10 fps: the prediction is ~40 px (a box width) ahead
    plain = run(frames, TrackerConfig(lost_expand_per_s=0.0))
    buffered = run(frames, TrackerConfig(lost_expand_per_s=0.5))
    assert {int(i) for s in plain for i in s.track_ids} == {1, 2}  # no overlap left: a new id
    assert {int(i) for s in buffered for i in s.track_ids} == {1}  # the widened boxes overlap: recovered
    assert buffered[20].track_ids.tolist() == [1]  # on the very frame it re-appears
    # a track lost for one frame is hardly widened: the same result as without the buffer
    short = _stop_behind_occluder(1)
    assert [s.track_ids.tolist() for s in run(short, TrackerConfig(lost_expand_per_s=0.5))] == [
        s.track_ids.tolist() for s in run(short, TrackerConfig(lost_expand_per_s=0.0))
    ]
    with pytest.raises(TrackerConfigError, match="lost_expand_per_s"):
        TrackerConfig(lost_expand_per_s=-0.1)


def test_low_match_lost_lets_a_low_score_detection_recover_a_lost_track() -> None:
    frames = [[(box(100 + 3 * t, 200), 0.9)] for t in range(8)]
    frames += [[] for _ in range(3)]
    frames += [[(box(100 + 3 * t, 200), 0.3)] for t in range(11, 16)]  # back, but scoring low
    bytetrack_rule = run(frames, TrackerConfig(low_match_lost=False))
    recovered = run(frames, TrackerConfig(low_match_lost=True))
    assert all(len(s) == 0 for s in bytetrack_rule[11:])  # a low score neither recovers nor starts a track
    assert all(s.track_ids.tolist() == [1] for s in recovered[11:])
    assert recovered[11].scores.tolist() == [0.3]


def test_observation_recovery_finds_a_lost_track_at_its_last_observed_box() -> None:
    frames = _stop_behind_occluder(10)  # re-appears where it vanished; the prediction walked ~40 px on
    plain = run(frames, TrackerConfig(observation_recovery=False))
    ocr = run(frames, TrackerConfig(observation_recovery=True))
    assert {int(i) for s in plain for i in s.track_ids} == {1, 2}
    assert {int(i) for s in ocr for i in s.track_ids} == {1}
    assert ocr[20].track_ids.tolist() == [1]  # on the very frame it re-appears
    # the gate: a detection behind the last observed box, overlapping it too little, is not taken
    far = frames[:20] + [[(box(136 - 30, 200), 0.9)] for _ in range(5)]
    assert {int(i) for s in run(far, TrackerConfig(observation_recovery=True)) for i in s.track_ids} == {1, 2}
    with pytest.raises(TrackerConfigError, match="ocr_match_thresh"):
        TrackerConfig(ocr_match_thresh=0.0)


def test_observation_recovery_leaves_the_stages_before_it_alone() -> None:
    # two walkers tracked without a gap: OCR has nothing left to recover, the result is the plain one
    frames = [[(box(100 + 4 * t, 200), 0.9), (box(400 - 4 * t, 200), 0.8)] for t in range(30)]
    plain = run(frames, TrackerConfig())
    ocr = run(frames, TrackerConfig(observation_recovery=True, observation_reupdate=True))
    assert [s.track_ids.tolist() for s in ocr] == [s.track_ids.tolist() for s in plain]
    assert all(np.array_equal(a.boxes_xyxy, b.boxes_xyxy) for a, b in zip(ocr, plain, strict=True))


def _speeds_up_behind_occluder() -> list[list[tuple[list[float], float]]]:
    """A walker at 2 px/frame for 15 frames, hidden for 5, then 6 px/frame: it re-appears 24 px ahead of
    the constant-velocity prediction (still overlapping it) and keeps its new pace."""
    frames: list[list[tuple[list[float], float]]] = [[(box(100 + 2 * t, 200), 0.9)] for t in range(15)]
    frames += [[] for _ in range(5)]
    frames += [[(box(128 + 6 * (t - 14), 200), 0.9)] for t in range(20, 30)]
    return frames


def test_observation_reupdate_is_the_filter_run_along_the_straight_gap() -> None:
    frames = _speeds_up_behind_occluder()
    oru = run(frames, TrackerConfig(observation_reupdate=True))
    plain = run(frames, TrackerConfig(observation_reupdate=False))
    # the same stream with the gap filled by virtual observations on the straight line from the last one
    # (frame 14, x 128) to the new one (frame 20, x 164): what ORU promises to have run
    filled = [*frames[:15], *[[(box(128 + 6 * (t - 14), 200), 0.9)] for t in range(15, 20)], *frames[20:]]
    reference = run(filled, TrackerConfig())
    assert all(s.track_ids.tolist() == [1] for s in oru[20:])
    for k in range(20, 30):
        assert np.allclose(oru[k].boxes_xyxy, reference[k].boxes_xyxy)
    assert not all(np.allclose(plain[k].boxes_xyxy, reference[k].boxes_xyxy) for k in range(20, 30))
    # a track matched in the frame right after its last one is not re-run (no gap): same as without ORU
    steady = [[(box(100 + 4 * t, 200), 0.9)] for t in range(20)]
    assert all(
        np.array_equal(a.boxes_xyxy, b.boxes_xyxy)
        for a, b in zip(run(steady, TrackerConfig(observation_reupdate=True)), run(steady), strict=True)
    )


def test_the_last_observation_moves_with_the_warp() -> None:
    # the walker of _stop_behind_occluder stops behind the occluder while the camera pans 10 px per frame:
    # it re-appears 100 px from where it was last seen, 40 px (a box width) short of the prediction
    frames = _stop_behind_occluder(10)[:20] + [[(box(236, 200), 0.9)] for _ in range(5)]
    pan = np.array([[1.0, 0.0, 10.0], [0.0, 1.0, 0.0]])
    warps: list[FloatArray | None] = [None] * 10 + [pan] * 10 + [None] * 5
    plain = run(frames, TrackerConfig(), warps=warps)
    for cfg in (
        TrackerConfig(observation_recovery=True),
        TrackerConfig(observation_recovery=True, observation_reupdate=True),
    ):
        steps = run(frames, cfg, warps=warps)
        assert {int(i) for s in steps for i in s.track_ids} == {1}
        assert steps[20].track_ids.tolist() == [1]
    assert {int(i) for s in plain for i in s.track_ids} == {1, 2}
