"""The shared config's tracker section and the tracker core's config name the same fields."""

from __future__ import annotations

from typing import Any

import pytest
from campus_shared import bounds
from campus_shared.config import CameraConfig, TrackerSettings
from campus_tracker.core.camera import tracker_config_from
from campus_tracker.core.config import TrackerConfig
from hypothesis import given, settings
from hypothesis import strategies as st


def test_tracker_settings_are_the_core_fields() -> None:
    assert set(TrackerSettings.model_fields) == set(TrackerConfig.field_names())


def test_unset_fields_take_the_core_defaults_and_set_ones_override() -> None:
    assert tracker_config_from(TrackerSettings()) == TrackerConfig()
    cfg = tracker_config_from(TrackerSettings(track_buffer_s=7, output_box="detection"))
    assert cfg.track_buffer_s == 7.0
    assert cfg.output_box == "detection"
    assert cfg.track_high_thresh == TrackerConfig().track_high_thresh


def test_an_override_the_core_refuses_is_caught_by_the_shared_model() -> None:
    with pytest.raises(ValueError, match="track_high_thresh"):
        CameraConfig(camera_id="c", name="n", tracker={"track_high_thresh": 1.5})


def test_the_bounds_tables_tracker_defaults_are_the_cores() -> None:
    core = TrackerConfig()
    assert core.track_high_thresh == bounds.TRACKER_DEFAULT_TRACK_HIGH_THRESH
    assert core.track_low_thresh == bounds.TRACKER_DEFAULT_TRACK_LOW_THRESH


_UNIT = st.floats(0.0, 1.0)
_SETTINGS = st.fixed_dictionaries(
    {},
    optional={
        "track_high_thresh": _UNIT,
        "track_low_thresh": _UNIT,
        "new_track_thresh": _UNIT,
        "match_thresh": st.floats(0.01, 1.0),
        "track_buffer_s": st.floats(0.0, 600.0),
        "aspect_ratio_thresh": st.floats(0.01, bounds.MAX_ASPECT_RATIO),
        "min_box_frac": st.floats(0.0, 1.0),
        "kalman_fps_scaling": st.floats(0.0, 2.0),
        "motion_compensation": st.booleans(),
        "motion_min_pairs": st.floats(1.0, 1000.0),
        "lost_expand_per_s": st.floats(0.0, 10.0),
        "low_match_lost": st.booleans(),
        "observation_recovery": st.booleans(),
        "ocr_match_thresh": st.floats(0.0, 1.0),
        "observation_reupdate": st.booleans(),
        "std_weight_position": st.floats(0.0, bounds.MAX_KALMAN_WEIGHT),
        "appearance_weight": _UNIT,
        "appearance_thresh": st.floats(0.0, 2.0),
        "output_box": st.sampled_from(["detection", "kalman"]),
    },
)


@given(_SETTINGS)
@settings(max_examples=200, deadline=None)
def test_every_tracker_section_the_shared_model_accepts_builds_a_core_config(values: dict[str, Any]) -> None:
    try:
        section = TrackerSettings.model_validate(values)
    except ValueError:
        return  # refused with its field: the API answers 422
    tracker_config_from(section)  # raises if the core refused what the shared model accepted


def test_the_lost_track_options_are_validated_with_their_field() -> None:
    with pytest.raises(ValueError, match="lost_expand_per_s"):
        CameraConfig(camera_id="c", name="n", tracker={"lost_expand_per_s": -0.1})
    with pytest.raises(ValueError, match="low_match_lost"):
        CameraConfig(camera_id="c", name="n", tracker={"low_match_lost": "sometimes"})
    cfg = tracker_config_from(TrackerSettings(lost_expand_per_s=0.2, low_match_lost=True))
    assert (cfg.lost_expand_per_s, cfg.low_match_lost) == (0.2, True)
    assert (TrackerConfig().lost_expand_per_s, TrackerConfig().low_match_lost) == (0.0, False)  # both off


def test_the_observation_centric_options_are_validated_with_their_field() -> None:
    with pytest.raises(ValueError, match="ocr_match_thresh"):
        CameraConfig(camera_id="c", name="n", tracker={"ocr_match_thresh": 0.0})
    with pytest.raises(ValueError, match="observation_reupdate"):
        CameraConfig(camera_id="c", name="n", tracker={"observation_reupdate": "yes please"})
    cfg = tracker_config_from(
        TrackerSettings(observation_recovery=True, ocr_match_thresh=0.8, observation_reupdate=True)
    )
    assert (cfg.observation_recovery, cfg.ocr_match_thresh, cfg.observation_reupdate) == (True, 0.8, True)
    core = TrackerConfig()
    assert (core.observation_recovery, core.observation_reupdate) == (False, False)  # both off
