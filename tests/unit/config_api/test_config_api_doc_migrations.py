"""The per-step migrations of stored config documents (campus_config_api.core.doc_migrations), pure."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from campus_config_api.core.doc_migrations import (
    DOCUMENT_STEPS,
    LEGACY_FPS,
    clear_refused_source,
    embed_frames_to_s,
    frame_counts_to_seconds,
    frame_counts_to_seconds_changes,
    give_zones_and_lines_ids,
    migrate_diff,
    migrate_document,
    redact_source_credentials,
    reset_out_of_bounds_fields,
    tracker_box_area_to_fraction,
    zone_frames_to_s,
)
from campus_detector.core.embed_budget import EmbedBudget, EmbedBudgetConfig
from campus_shared.config import CameraConfig, Zone, element_id
from campus_tracker.core.scene.zones import ZoneRules


def _doc(**fields: Any) -> dict[str, Any]:
    return {**CameraConfig(camera_id="cam1", name="Gate", revision=3).model_dump(mode="json"), **fields}


def test_credentials_leave_the_source_and_the_secret_is_named() -> None:
    doc = _doc(source="rtsp://admin:hunter2@10.0.0.5:554/stream1")
    out = redact_source_credentials(doc)
    assert out["source"] == "rtsp://10.0.0.5:554/stream1"
    assert out["source_secret"] == "cam1_source"
    assert doc["source"].startswith("rtsp://admin:hunter2@"), "the input is not changed"
    assert redact_source_credentials(_doc(source="rtsp://10.0.0.5/s")) == _doc(source="rtsp://10.0.0.5/s")
    kept = redact_source_credentials(_doc(source="rtsp://u:p@10.0.0.5/s", source_secret="gate_cam"))
    assert kept["source_secret"] == "gate_cam"


def test_a_refused_source_is_cleared() -> None:
    for source in ("file:///etc/passwd", "/data/clip.avi", "concat:a|b", "http://127.0.0.1:8080/"):
        assert clear_refused_source(_doc(source=source))["source"] == ""
    assert clear_refused_source(_doc(source="pets09/vtest.avi"))["source"] == "pets09/vtest.avi"


def test_out_of_bounds_fields_take_their_defaults_and_the_rest_stays() -> None:
    doc = _doc(frame_size_px=[10**12, 720], area="North")
    doc["detector"] = {**doc["detector"], "classes": [10**40], "conf_thres": 0.3, "input_size_hw": [32, 32]}
    doc["zones"] = [{"name": "z", "polygon": [[0.1, 0.1], [0.5, 0.1], [0.5, 0.6]], "capacity": 2**63}]
    doc["map_calibration"] = {"method": "seed", "angle_deg": None, "offset": [1e300, 0.0]}
    out = reset_out_of_bounds_fields(doc)
    config = CameraConfig.model_validate(out)
    default = CameraConfig(camera_id="cam1", name="Gate")
    assert config.frame_size_px == default.frame_size_px
    assert config.detector.classes == default.detector.classes
    assert config.detector.input_size_hw == default.detector.input_size_hw
    assert config.detector.conf_thres == 0.3
    assert config.zones[0].capacity is None
    assert config.zones[0].name == "z"
    assert config.area == "North"
    assert config.map_calibration is not None
    assert config.map_calibration.method == "seed"


def test_a_document_that_cannot_be_mended_is_left_as_it_was() -> None:
    doc = _doc(name="")  # a required field: never reset
    assert reset_out_of_bounds_fields(doc) == doc


def test_every_step_in_order_and_audit_diffs() -> None:
    stored = _doc(source="rtsp://admin:hunter2@cam.example.edu/live", broker_host="b" * 1000)
    out = migrate_document(stored)
    config = CameraConfig.model_validate(out)
    assert config.source == "rtsp://cam.example.edu/live"
    assert config.source_secret == "cam1_source"
    assert config.broker_host is None
    assert "hunter2" not in str(out)
    diff: list[dict[str, Any]] = [
        {"op": "add", "path": "/source", "new": "rtsp://admin:hunter2@cam.example.edu/live"},
        {"op": "replace", "path": "/source", "old": "rtsp://a:b@x.example.edu/", "new": "0"},
        {"op": "remove", "path": "", "old": stored},
        {"op": "replace", "path": "/name", "old": "a", "new": "b"},
    ]
    moved = migrate_diff(diff)
    assert "hunter2" not in str(moved)
    assert "a:b@" not in str(moved)
    assert moved[0]["new"] == "rtsp://cam.example.edu/live"
    assert moved[3] == diff[3]


def test_the_trackers_pixel_box_area_becomes_a_fraction_of_the_frame() -> None:
    stored = _doc(frame_size_px=[768, 576])
    stored["tracker"] = {**stored["tracker"], "min_box_area": 1000.0}
    out = tracker_box_area_to_fraction(stored)
    assert "min_box_area" not in out["tracker"]
    assert out["tracker"]["min_box_frac"] == 1000.0 / (768 * 576)
    assert CameraConfig.model_validate(migrate_document(stored)).tracker.min_box_frac == 1000.0 / (768 * 576)
    assert "min_box_area" in stored["tracker"], "the input is not changed"
    untouched = _doc()
    assert tracker_box_area_to_fraction(untouched) is untouched
    nonsense = _doc()
    nonsense["tracker"] = {**nonsense["tracker"], "min_box_area": "big"}
    assert tracker_box_area_to_fraction(nonsense)["tracker"].get("min_box_frac") is None


SQUARE = [[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]]


def _pre_id_doc(camera_id: str, line: str, other: str, other_line: str) -> dict[str, Any]:
    """A document as stored before ids: zones and lines by name, associations naming the other line."""
    doc = CameraConfig(camera_id=camera_id, name=camera_id).model_dump(mode="json")
    doc["zones"] = [{"name": "Main plaza", "polygon": SQUARE}]
    doc["lines"] = [
        {
            "name": line,
            "start": [0.5, 0.0],
            "end": [0.5, 1.0],
            "handoff": True,
            "associations": [{"camera_id": other, "line": other_line}],
        }
    ]
    return doc


def test_zones_and_lines_get_ids_and_associations_name_them() -> None:
    a = _pre_id_doc("cam1", "East gate", "cam2", "West gate")
    b = _pre_id_doc("cam2", "West gate", "cam1", "East gate")
    out_a, out_b = give_zones_and_lines_ids(a), give_zones_and_lines_ids(b)
    assert "id" not in a["zones"][0]  # the input is not changed
    assert out_a["zones"][0]["id"] == element_id("Main plaza") == "main_plaza_" + out_a["zones"][0]["id"][-6:]
    assert out_a["lines"][0]["id"] == element_id("East gate")
    # both ends agree without reading the other document: the reference is the id the line itself got
    assert out_a["lines"][0]["associations"] == [{"camera_id": "cam2", "line_id": out_b["lines"][0]["id"]}]
    assert out_b["lines"][0]["associations"] == [{"camera_id": "cam1", "line_id": out_a["lines"][0]["id"]}]
    config_a = CameraConfig.model_validate(out_a)
    assert config_a.zones[0].name == "Main plaza"  # the name stays, as a label
    # idempotent: a second run (revision 0004 re-applies every step) changes nothing
    assert give_zones_and_lines_ids(out_a) == out_a
    assert migrate_document(migrate_document(a)) == migrate_document(a)


def test_ids_already_given_are_kept() -> None:
    doc = _pre_id_doc("cam1", "gate", "cam2", "door")
    doc["zones"][0]["id"] = "plaza"
    doc["lines"][0]["id"] = "gate-7"
    doc["lines"][0]["associations"] = [{"camera_id": "cam2", "line_id": "door-9"}]
    assert give_zones_and_lines_ids(doc) == doc


def test_the_id_step_runs_before_the_bounds_reset() -> None:
    names = [step.__name__ for step in DOCUMENT_STEPS]
    assert names.index("give_zones_and_lines_ids") < names.index("reset_out_of_bounds_fields")


def _old_frames_doc(embed_frames: object, zone_frames: object) -> dict[str, Any]:
    """A document as stored before the frame counts became seconds."""
    doc = _doc()
    doc["detector"] = {k: v for k, v in doc["detector"].items() if k != "embed_every_s"}
    doc["detector"]["embed_every_n_frames"] = embed_frames
    doc["zones"] = [{"name": "plaza", "polygon": SQUARE, "min_frames_inside": zone_frames}]
    return doc


def test_frame_counts_become_seconds_at_7_fps() -> None:
    stored = _old_frames_doc(5, 3)
    out, notes = frame_counts_to_seconds_changes(stored)
    assert out["detector"]["embed_every_s"] == embed_frames_to_s(5) == 0.643
    assert out["zones"][0]["min_inside_s"] == zone_frames_to_s(3) == 0.214
    assert "embed_every_n_frames" not in out["detector"]
    assert "min_frames_inside" not in out["zones"][0]
    assert "embed_every_n_frames" in stored["detector"], "the input is not changed"
    assert notes == [
        "detector.embed_every_n_frames 5 (frames) -> detector.embed_every_s 0.643 (seconds, at 7 fps)",
        "zones.0.min_frames_inside 3 (frames) -> zones.0.min_inside_s 0.214 (seconds, at 7 fps)",
    ]
    config = CameraConfig.model_validate(migrate_document(stored))
    assert (config.detector.embed_every_s, config.zones[0].min_inside_s) == (0.643, 0.214)
    # idempotent (revision 0004 re-applies every step), and a document without the old fields is untouched
    assert frame_counts_to_seconds(out) is out
    assert migrate_document(migrate_document(stored)) == migrate_document(stored)
    assert zone_frames_to_s(1) == 0.0


def test_a_new_field_wins_and_nonsense_takes_the_default() -> None:
    both = _old_frames_doc(5, 3)
    both["detector"]["embed_every_s"] = 2.0
    both["zones"][0]["min_inside_s"] = 1.5
    out, notes = frame_counts_to_seconds_changes(both)
    assert (out["detector"]["embed_every_s"], out["zones"][0]["min_inside_s"]) == (2.0, 1.5)
    assert all("dropped" in n for n in notes)
    bad = CameraConfig.model_validate(migrate_document(_old_frames_doc("five", 0)))
    assert bad.detector.embed_every_s == 0.7
    assert bad.zones[0].min_inside_s == 0.25
    huge = CameraConfig.model_validate(migrate_document(_old_frames_doc(10**6, 10**6)))
    assert huge.detector.embed_every_s == 0.7, "out of bounds after conversion: the bounds step resets it"


@pytest.mark.parametrize("frames", [1, 2, 3, 5, 7, 20, 1000])
def test_converted_values_behave_as_the_frame_counts_did_at_7_fps(frames: int) -> None:
    """The embedding budget picks a standing person every N frames, a zone flips on the N-th sighting."""
    budget = EmbedBudget(EmbedBudgetConfig(every_s=embed_frames_to_s(frames)))
    n = 3 * frames + 1
    picks = [i for i in range(n) if len(budget.select(i / LEGACY_FPS, [[0.2, 0.2, 0.25, 0.4]]))]
    assert picks == list(range(0, n, frames))
    zone = Zone(name="z", polygon=[(0.0, 0.0), (0.5, 0.0), (0.5, 1.0), (0.0, 1.0)])
    rules = ZoneRules([zone.model_copy(update={"min_inside_s": zone_frames_to_s(frames)})])
    rules.add_rows(1)
    flips = [
        i
        for i in range(n)
        if rules.update(np.array([0]), np.array([[True]]), i / LEGACY_FPS)  # inside from frame 0
    ]
    assert flips == [frames - 1]


def test_the_frames_step_runs_before_the_bounds_reset() -> None:
    names = [step.__name__ for step in DOCUMENT_STEPS]
    assert names.index("frame_counts_to_seconds") < names.index("reset_out_of_bounds_fields")
