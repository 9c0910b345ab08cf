"""The identity split on appearance drift (a track whose box moved onto another person gets a fresh
identity: ``campus_tracker.core.drift`` and the planner's use of it), the exit of a track that ends past
the handoff line without crossing it, and the entry of a track first seen past the line."""

from __future__ import annotations

import numpy as np
import pytest
from campus_shared.config import CameraConfig, Line, LineRef, ReidSettings
from campus_tracker.core.appearance import AppearanceBank, AppearanceConfig
from campus_tracker.core.drift import DriftConfig, DriftMonitor, reference_similarity
from campus_tracker.core.errors import TrackerInputError
from campus_tracker.core.handoff import (
    GlobalIds,
    HandoffCrossing,
    HandoffPlanner,
    HandoffRequest,
    drift_config,
    exit_sides,
)

D = 16
REF = (LineRef(camera_id="east", line_id="edge"),)


def _person(axis: int, n: int, seed: int) -> np.ndarray:
    """``n`` unit samples of one "person": around one axis, with some spread."""
    rng = np.random.default_rng(seed)
    v = np.zeros((n, D), np.float32)
    v[:, axis] = 1.0
    v += rng.normal(0.0, 0.15, size=v.shape).astype(np.float32)
    out: np.ndarray = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


def test_one_person_never_drifts() -> None:
    mon = DriftMonitor(DriftConfig())
    for t, v in enumerate(_person(0, 60, 1)):
        assert mon.observe(1, float(t), v[None]) is None


def test_another_person_drifts_at_the_first_of_the_window() -> None:
    mon = DriftMonitor(DriftConfig(window=3))
    for t, v in enumerate(_person(0, 10, 2)):
        assert mon.observe(1, float(t), v[None]) is None
    other = _person(5, 3, 3)
    assert mon.observe(1, 10.0, other[0][None]) is None
    assert mon.observe(1, 11.0, other[1][None]) is None
    assert mon.observe(1, 12.0, other[2][None]) == 10.0  # split where the other person's samples began
    # the new identity starts from the drifted window: more of the other person is no drift
    for t, v in enumerate(_person(5, 10, 4)):
        assert mon.observe(1, 13.0 + t, v[None]) is None


def test_one_odd_sample_does_not_split() -> None:
    mon = DriftMonitor(DriftConfig(window=3))
    samples = _person(0, 20, 5)
    samples[12] = _person(7, 1, 6)[0]  # one bad crop (another person's box for a frame)
    assert all(mon.observe(1, float(t), v[None]) is None for t, v in enumerate(samples))


def test_reference_similarity_is_the_mean_over_the_reference() -> None:
    ref = np.eye(D, dtype=np.float32)[:4]
    assert reference_similarity(ref[0], ref) == pytest.approx(0.25)  # one of four alike, not the best pair


def test_a_look_alike_that_matches_one_reference_sample_still_drifts() -> None:
    mon = DriftMonitor(DriftConfig(window=3, reference=8))
    first = _person(0, 8, 11)
    for t, v in enumerate(first):
        assert mon.observe(1, float(t), v[None]) is None
    # the new person looks like one odd sample the reference holds: the mean over the reference still drifts
    other = _person(6, 3, 12)
    mon2 = DriftMonitor(DriftConfig(window=3, reference=8))
    odd = first.copy()
    odd[3] = other[0]
    assert all(mon2.observe(1, float(t), v[None]) is None for t, v in enumerate(odd))
    outs = [mon2.observe(1, 8.0 + k, v[None]) for k, v in enumerate(other)]
    assert outs == [None, None, 8.0]


def test_bad_settings_are_refused() -> None:
    with pytest.raises(TrackerInputError):
        DriftConfig(window=0)
    with pytest.raises(TrackerInputError):
        DriftConfig(reference=2, min_reference=3)


def test_global_ids_split_gives_a_fresh_own_id() -> None:
    ids = GlobalIds("west", 7)
    ids.assign(3, "east-1-7", revision=2)
    assert ids.split(3) == ("west-3-7", "east-1-7")
    assert ids.of(3) == ids.own(3) == "west-3.1-7"
    assert ids.born(3) == "west-3-7"
    assert ids.revision(3) == 0  # the new uid's revisions start over
    assert ids.assign(3, "east-2-7", revision=1)
    ids.drop([3])
    assert ids.own(3) == "west-3-7"


def _feed(bank: AppearanceBank, t: float, track: int, v: np.ndarray) -> None:
    bank.update(t, [track], v[None])


def test_planner_splits_a_drifting_track_and_ends_the_identity_it_held() -> None:
    planner = HandoffPlanner({"edge": REF}, samples_k=4, drift=DriftConfig(window=3, reference=8))
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    first = _person(0, 6, 7)
    for t in range(4):
        _feed(bank, float(t), 1, first[t])
        planner.step(float(t), [HandoffCrossing(1, "edge", False, 0.0)] if t == 0 else [], bank, ids)
    ids.assign(1, "east-9-1", revision=1)  # its entry was matched
    for t in range(4, 6):
        _feed(bank, float(t), 1, first[t])
        assert planner.step(float(t), [], bank, ids) == ()
    assert len(planner.splits) == 0
    other = _person(9, 3, 8)
    out: tuple[HandoffRequest, ...] = ()
    for k, t in enumerate(range(6, 9)):
        _feed(bank, float(t), 1, other[k])
        out = planner.step(float(t), [], bank, ids)
    assert list(planner.splits) == [(1, 6.0)]
    (end,) = out
    assert isinstance(end, HandoffRequest)
    assert end.kind == "end"
    assert end.global_id == "east-9-1"
    assert end.track_uid == "west-1-1"
    assert ids.of(1) == "west-1.1-1"
    # the new identity's samples are the other person's only: an exit now sends those
    assert bank.samples(1) == 3
    np.testing.assert_allclose(bank.first_samples(1), other, atol=1e-6)
    (exit_,) = planner.step(9.0, [HandoffCrossing(1, "edge", True, 9.0)], bank, ids)
    assert exit_.kind == "exit"
    assert exit_.global_id == "west-1.1-1"
    assert exit_.track_uid == ""
    # ending it later reports the new identity's end (it took part in a handoff again)
    (end2,) = planner.step(10.0, [], bank, ids, ended_ids=[1])
    assert end2.kind == "end"
    assert end2.global_id == "west-1.1-1"


def test_a_track_that_never_took_part_splits_without_an_end() -> None:
    planner = HandoffPlanner({"edge": REF}, samples_k=4, drift=DriftConfig(window=3))
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    samples = np.concatenate([_person(0, 6, 9), _person(9, 3, 10)])
    outs: list[HandoffRequest] = []
    for t, v in enumerate(samples):
        _feed(bank, float(t), 2, v)
        outs += planner.step(float(t), [], bank, ids)
    assert outs == []
    assert ids.of(2) == "west-2.1-1"


def test_camera_config_turns_the_split_on_by_default_and_off_with_null() -> None:
    cfg = CameraConfig(camera_id="c1", name="c1")
    drift = drift_config(cfg)
    assert drift is not None
    assert drift.min_similarity == cfg.reid.drift_min_similarity
    assert drift.reference == cfg.reid.samples_k
    off = cfg.model_copy(update={"reid": ReidSettings(drift_min_similarity=None)})
    assert drift_config(off) is None


# --- tracks that end past the handoff line without crossing it --------------------------------------


def _edge_camera() -> CameraConfig:
    """A camera with one vertical handoff line at x = 0.8 whose exit side is to its right (x > 0.8)."""
    line = Line(
        name="edge",
        start=(0.8, 0.0),
        end=(0.8, 1.0),
        handoff=True,
        exit_direction="right_to_left",
        associations=REF,
    )
    return CameraConfig(camera_id="west", name="west", lines=(line,))


def test_exit_sides_name_the_line_a_track_is_past() -> None:
    sides = exit_sides(_edge_camera(), {1: (0.9, 0.25), 2: (0.5, 0.5), 3: (0.9, 1.5)})
    assert sides[2] is None  # inside the view
    assert sides[3] is None  # beyond the line's end
    side = sides[1]
    assert side is not None
    assert side[0] == "edge"
    assert side[1] == pytest.approx(0.25)
    assert exit_sides(CameraConfig(camera_id="c", name="c"), {1: (0.9, 0.5)}) == {1: None}


def _past_line_run(frames: int, planner: HandoffPlanner, track: int = 4) -> list[HandoffRequest]:
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    samples = _person(0, frames, 13)
    out: list[HandoffRequest] = []
    for t in range(frames):
        _feed(bank, float(t), track, samples[t])
        out += planner.step(float(t), [], bank, ids, sides={track: ("edge", 0.4)})
    out += planner.step(float(frames), [], bank, ids, ended_ids=[track], sides={})
    return out


def test_a_track_that_ends_past_the_line_without_crossing_is_an_exit() -> None:
    planner = HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0, born_entries=False)
    out = _past_line_run(6, planner)
    assert [r.kind for r in out] == ["exit", "end"]
    exit_ = out[0]
    assert exit_.line == "edge"
    assert exit_.position_norm == pytest.approx(0.4)
    assert exit_.t_s == 5.0  # when it was last seen past the line
    assert exit_.embeddings.shape == (4, D)


def test_a_fragment_past_the_line_is_no_exit() -> None:
    # two samples (fewer than K) and 1 s past the line (under entry_timeout_s): a broken track's piece
    planner = HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0)
    assert _past_line_run(2, planner) == []


def test_a_track_that_crossed_is_not_handed_off_again_at_its_end() -> None:
    planner = HandoffPlanner({"edge": REF}, samples_k=4)
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    for t, v in enumerate(_person(0, 6, 14)):
        _feed(bank, float(t), 5, v)
        crossing = [HandoffCrossing(5, "edge", True, float(t))] if t == 3 else []
        planner.step(float(t), crossing, bank, ids, sides={5: ("edge", 0.5)} if t >= 3 else {5: None})
    out = planner.step(6.0, [], bank, ids, ended_ids=[5], sides={})
    assert [r.kind for r in out] == ["end"]  # its exit went when it crossed


# --- tracks first seen past the handoff line -----------------------------------------------------------


def test_a_track_first_seen_past_the_line_is_an_entry_from_there() -> None:
    """It came in from the far side and walked back without crossing: an entry from its first frame (its
    first K samples) and, at its end, the exit of a track that ended past the line."""
    planner = HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0, born_entries=True)
    out = _past_line_run(6, planner)
    assert [r.kind for r in out] == ["entry", "exit", "end"]
    entry, exit_ = out[0], out[1]
    assert (entry.line, entry.t_s) == ("edge", 0.0)
    assert entry.position_norm == pytest.approx(0.4)
    assert entry.embeddings.shape == (4, D)
    assert np.allclose(entry.embeddings, _person(0, 6, 13)[:4])  # its first K
    assert exit_.t_s == 5.0


def _born_then_crossing(cross_at: int, frames: int = 8) -> list[HandoffRequest]:
    """Track 6 first seen past the line at t = 0 that crosses it inward at ``cross_at``."""
    planner = HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0, born_entries=True)
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    out: list[HandoffRequest] = []
    for t, v in enumerate(_person(0, frames, 15)):
        if t != 1:  # one frame without a sample: the held entry is due at t = 4 (its 4th sample)
            _feed(bank, float(t), 6, v)
        crossing = [HandoffCrossing(6, "edge", False, float(t), 0.7)] if t == cross_at else []
        out += planner.step(float(t), crossing, bank, ids, sides={6: ("edge", 0.5) if t < cross_at else None})
    return out


def test_a_crossing_after_the_entry_from_where_it_was_first_seen_sends_no_second_one() -> None:
    out = _born_then_crossing(cross_at=6)
    assert [(r.kind, r.t_s, r.position_norm) for r in out] == [("entry", 0.0, 0.5)]


def test_a_crossing_while_that_entry_is_held_replaces_it() -> None:
    out = _born_then_crossing(cross_at=2)
    assert [(r.kind, r.t_s, r.position_norm) for r in out] == [("entry", 2.0, 0.7)]


def test_a_fragment_first_seen_past_the_line_sends_no_entry() -> None:
    """Two frames seen, then lost in the tracker's buffer until it ends: the time lost does not count."""
    planner = HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0, born_entries=True)
    ids = GlobalIds("west", 1)
    bank = AppearanceBank(AppearanceConfig(samples_k=4))
    out: list[HandoffRequest] = []
    for t, v in enumerate(_person(0, 2, 16)):
        _feed(bank, float(t), 7, v)
        out += planner.step(float(t), [], bank, ids, sides={7: ("edge", 0.5)})
    for t in range(2, 6):
        out += planner.step(float(t), [], bank, ids, sides={})
    out += planner.step(6.0, [], bank, ids, ended_ids=[7], sides={})
    assert out == []


def test_entries_of_tracks_first_seen_past_the_line_are_off_by_default() -> None:
    out = _past_line_run(6, HandoffPlanner({"edge": REF}, samples_k=4, entry_timeout_s=3.0))
    assert [r.kind for r in out] == ["exit", "end"]
