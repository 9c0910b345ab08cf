"""The scene tool (``campus_tools.scene``): scene files with defaults and located errors, events JSON lines,
map CSV, the counts tool, and the ground-plane accuracy of a homography fitted on PETS09's gt."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from campus_tools.scene import (
    SceneFileError,
    SceneRecorder,
    add_scene_args,
    ground_plane_accuracy,
    load_scene,
    main,
    open_scene_recorder,
    parse_scene,
    read_mot_tracks,
    spread_points,
)
from campus_tracker.core.bytetrack import ByteTracker
from campus_tracker.core.config import TrackerConfig

SCENE = {
    "frame_size_px": [100, 100],
    "lines": [{"name": "gate", "start": [0.5, 0.0], "end": [0.5, 1.0], "min_travel_norm": 0.02}],
    "zones": [
        {"name": "plaza", "polygon": [[0.6, 0.2], [0.9, 0.2], [0.9, 0.8], [0.6, 0.8]], "min_inside_s": 0.1}
    ],
    "map_calibration": {
        "method": "homography",
        "pairs": [
            {"image": [0, 0], "map_m": [0, 0]},
            {"image": [1, 0], "map_m": [10, 0]},
            {"image": [1, 1], "map_m": [10, 10]},
            {"image": [0, 1], "map_m": [0, 10]},
        ],
    },
}


def test_missing_fields_take_defaults() -> None:
    cfg = parse_scene({"zones": SCENE["zones"]})
    assert cfg.camera_id == "offline"
    assert cfg.zones[0].anchor == "foot"
    assert cfg.lines == ()


@pytest.mark.parametrize(
    ("doc", "where"),
    [
        ({"zones": [{"name": "z", "polygon": [[0, 0], [1, 1], [1, 0], [0, 1]]}]}, "zones.0.polygon"),
        ({"lines": [{"name": "l", "start": [0, 0], "end": [2, 0]}]}, "lines.0.end.0"),
        ({"linez": []}, "linez"),
        ({"zones": [{"name": "z", "polygon": [[0, 0], [1, 0], [1, 1]], "anchr": "foot"}]}, "zones.0.anchr"),
    ],
)
def test_wrong_field_is_named(doc: dict[str, object], where: str) -> None:
    with pytest.raises(SceneFileError, match=where.replace(".", r"\.")):
        parse_scene(doc, "s.json")


def test_unreadable_scene_file(tmp_path: Path) -> None:
    bad = tmp_path / "s.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(SceneFileError, match="cannot read scene JSON"):
        load_scene(bad)
    bad.write_text("[1, 2]", encoding="utf-8")
    with pytest.raises(SceneFileError, match="JSON object"):
        load_scene(bad)


def _walk_tracks(tmp_path: Path) -> Path:
    """A MOT file: track 1 walks left to right across the gate and into the plaza; track 2 stands still."""
    rows = []
    for f in range(1, 11):
        x = 20 + 7 * (f - 1)  # foot x in pixels: 20 .. 83
        rows.append(f"{f},1,{x - 5},{40},{10},{30},1,-1,-1,-1")
        rows.append(f"{f},2,10,10,10,30,1,-1,-1,-1")
    path = tmp_path / "tracks.txt"
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def test_events_jsonl_and_map_csv(tmp_path: Path) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE), encoding="utf-8")
    seqinfo = tmp_path / "seqinfo.ini"
    seqinfo.write_text(
        "[Sequence]\nname=t\nframeRate=10\nseqLength=10\nimWidth=100\nimHeight=100\n", encoding="utf-8"
    )
    events, map_csv = tmp_path / "out" / "events.jsonl", tmp_path / "out" / "map.csv"
    status = main(
        [
            "--scene",
            str(scene),
            "--tracks",
            str(_walk_tracks(tmp_path)),
            "--seqinfo",
            str(seqinfo),
            "--events-out",
            str(events),
            "--map-out",
            str(map_csv),
        ]
    )
    assert status == 0
    records = [json.loads(line) for line in events.read_text(encoding="utf-8").splitlines()]
    kinds = [(r["type"], r["track_id"]) for r in records]
    assert kinds[:2] == [("line_crossed", 1), ("zone_entered", 1)]
    crossing = records[0]
    assert crossing["line"] == "gate"
    assert crossing["direction"] == "out"  # left to right in the image is right_to_left of a downward line
    assert isinstance(crossing["frame"], int)
    entered = records[1]
    assert entered["zone"] == "plaza"
    assert ("zone_left", 1) in kinds  # the track ends after the last frame (its visit is closed)
    lines = map_csv.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "frame,track_id,map_x,map_y"
    first = lines[1].split(",")
    assert first[:2] == ["1", "1"] or first[:2] == ["1", "2"]
    # Foot of track 2 at (15, 40) px = (0.15, 0.40) normalised = (1.5 m, 4.0 m) on the map.
    row2 = next(ln for ln in lines[1:] if ln.split(",")[1] == "2")
    assert [float(v) for v in row2.split(",")[2:]] == pytest.approx([1.5, 4.0], abs=1e-3)
    assert len(lines) == 1 + 20


def test_reference_option_prints_counts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE), encoding="utf-8")
    seqinfo = tmp_path / "seqinfo.ini"
    seqinfo.write_text(
        "[Sequence]\nframeRate=10\nseqLength=10\nimWidth=100\nimHeight=100\n", encoding="utf-8"
    )
    argv = ["--scene", str(scene), "--tracks", str(_walk_tracks(tmp_path)), "--seqinfo", str(seqinfo)]
    assert main([*argv, "--reference"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    eng = json.loads(capsys.readouterr().out)
    assert ref["line_counts"] == eng["line_counts"] == {"gate": {"in": 0, "out": 1}}
    assert ref["zone_visits"] == eng["zone_visits"] == {"plaza": 1}


def test_bad_scene_gives_exit_status_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"zones": [{"name": "z", "polygon": [[0, 0], [1, 1]]}]}), encoding="utf-8")
    seqinfo = tmp_path / "seqinfo.ini"
    seqinfo.write_text("[Sequence]\nframeRate=10\nseqLength=1\nimWidth=10\nimHeight=10\n", encoding="utf-8")
    status = main(["--scene", str(scene), "--tracks", str(_walk_tracks(tmp_path)), "--seqinfo", str(seqinfo)])
    assert status == 2
    assert "zones.0.polygon" in capsys.readouterr().err


def test_options_for_offline_tools(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    add_scene_args(parser)
    assert open_scene_recorder(parser.parse_args([]), (10, 10), 10.0) is None
    with pytest.raises(SceneFileError, match="need --scene"):
        open_scene_recorder(parser.parse_args(["--events-out", "e.jsonl"]), (10, 10), 10.0)
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(SCENE), encoding="utf-8")
    rec = open_scene_recorder(parser.parse_args(["--scene", str(scene)]), (100, 100), 10.0)
    assert isinstance(rec, SceneRecorder)
    rec.close()


def test_recorder_takes_tracker_steps() -> None:
    rec = SceneRecorder(parse_scene(SCENE), (100, 100), 10.0)
    tracker = ByteTracker(TrackerConfig(), 10.0)
    for f in range(1, 18):
        x = 20.0 + 4.0 * (f - 1)  # foot x 20 .. 84 px
        box = np.array([[x - 10.0, 40.0, x + 10.0, 70.0]])
        rec.feed_tracker_step(f, tracker.update(box, np.array([0.95])))
    summary = rec.close()
    assert summary.line_counts == {"gate": {"in": 0, "out": 1}}
    assert summary.zone_visits == {"plaza": 1}
    assert summary.frames == 17


def test_read_mot_tracks_sorts_and_filters(tmp_path: Path) -> None:
    path = tmp_path / "gt.txt"
    path.write_text("2,1,0,0,10,10,1\n1,2,0,0,10,10,0\n1,1,5,5,10,20,1\n", encoding="utf-8")
    tracks = read_mot_tracks(path, min_conf=1.0)
    assert tracks.frames.tolist() == [1, 2]
    assert tracks.boxes_xyxy[0].tolist() == [5.0, 5.0, 15.0, 25.0]
    with pytest.raises(SceneFileError, match="missing"):
        read_mot_tracks(tmp_path / "missing.txt")
    path.write_text("1,2,3\n", encoding="utf-8")
    with pytest.raises(SceneFileError, match="at least 6 columns"):
        read_mot_tracks(path)


def test_spread_points_picks_one_per_cell() -> None:
    pts = np.array([[0.1, 0.1], [0.17, 0.16], [0.9, 0.9], [0.5, 0.5], [0.55, 0.45]])
    assert sorted(spread_points(pts, (3, 3)).tolist()) == [1, 2, 3]


def test_tracker_classes_reach_the_scene() -> None:
    rec = SceneRecorder(parse_scene({"frame_size_px": [200, 200]}), (200, 200), 10.0)
    tracker = ByteTracker(TrackerConfig(), 10.0)
    step = None
    for f in range(1, 6):
        boxes = np.array([[100.0, 50.0, 130.0, 140.0], [104.0, 70.0, 126.0, 95.0]])  # a person, a backpack
        step = rec.feed_tracker_step(
            f, tracker.update(boxes, np.array([0.95, 0.9])), class_ids=np.array([0, 24])
        )
    assert step is not None
    by_class = {t.class_id: t for t in step.tracks}
    assert set(by_class) == {0, 24}
    assert by_class[0].carried_class_ids == (24,)
    assert by_class[24].carried_by == by_class[0].track_id


def test_ground_plane_accuracy(pets09_dir: Path) -> None:
    acc = ground_plane_accuracy(pets09_dir / "gt" / "gt.txt", (768, 576))
    assert 6 <= acc.pairs_used <= 9  # one per grid cell that has gt foot points
    assert acc.points_checked > 4000
    assert acc.median_m < 0.5
    assert acc.p95_m < 1.0


def test_a_scene_file_with_frame_counts_is_converted_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Old scene files still load: frame counts become seconds at 7 fps, as the config service's stored
    documents do, with a warning that names the new field."""
    old = {
        "detector": {"embed_every_n_frames": 5},
        "zones": [{"name": "plaza", "polygon": [[0.6, 0.2], [0.9, 0.2], [0.9, 0.8]], "min_frames_inside": 3}],
    }
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old), encoding="utf-8")
    with caplog.at_level("WARNING", logger="campus_tools.scene"):
        cfg = load_scene(path)
    assert cfg.detector.embed_every_s == 0.643
    assert cfg.zones[0].min_inside_s == 0.214
    warned = [r.getMessage() for r in caplog.records]
    assert any("detector.embed_every_s" in m and str(path) in m for m in warned), warned
    assert any("zones.0.min_inside_s" in m for m in warned), warned
    # a file with the new fields loads without a word
    caplog.clear()
    with caplog.at_level("WARNING", logger="campus_tools.scene"):
        load_scene_values = parse_scene({"zones": SCENE["zones"]})
    assert load_scene_values.zones[0].min_inside_s == 0.1
    assert caplog.records == []
