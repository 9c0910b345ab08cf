"""Issue 3's counting acceptance on real data: the full pipeline (YOLOX + tracker + scene rules) on the whole
PETS09-S2L1 clip, with a line across the walkway and two zones (tests/scenes/pets09_walkway.json): crossing
counts per direction and zone visits within 10 % of the same rules applied to the gt tracks (computed here,
never typed in)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from campus_shared.paths import REPO_ROOT, default_data_dir
from campus_tools.motio import read_seqinfo
from campus_tools.scene import load_scene, read_mot_tracks, reference_counts

pytestmark = pytest.mark.e2e
SCENE = REPO_ROOT / "tests" / "scenes" / "pets09_walkway.json"
TOLERANCE = 0.10


def test_pipeline_counts_match_ground_truth(tmp_path: Path) -> None:
    pets = default_data_dir() / "pets09_s2l1"
    if not (pets / "vtest.avi").is_file():
        pytest.fail(f"PETS09-S2L1 not found: looked for vtest.avi in {pets} (run `make data`)")
    events = tmp_path / "events.jsonl"
    cmd = [
        sys.executable,
        "-m",
        "campus_tools.pipeline",
        "--source",
        str(pets / "vtest.avi"),
        "--seqinfo",
        str(pets / "seqinfo.ini"),
        "--out",
        str(tmp_path / "pets.txt"),
        "--scene",
        str(SCENE),
        "--events-out",
        str(events),
        "--quiet",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = [json.loads(line) for line in events.read_text(encoding="utf-8").splitlines()]
    assert all({"type", "frame", "track_id"} <= set(r) for r in rows)
    crossings = Counter(
        r["direction"] for r in rows if r["type"] == "line_crossed" and r["line"] == "walkway"
    )
    visits = Counter(r["zone"] for r in rows if r["type"] == "zone_entered" and r.get("continues") is None)

    info = read_seqinfo(pets / "seqinfo.ini")
    expected = reference_counts(
        load_scene(SCENE),
        read_mot_tracks(pets / "gt" / "gt.txt", min_conf=1.0),
        (info.im_width, info.im_height),
        info.frame_rate_hz,
    )
    problems = []
    for direction, n_exp in expected.line_counts["walkway"].items():
        if abs(crossings[direction] - n_exp) > TOLERANCE * n_exp:
            problems.append(f"walkway {direction}: {crossings[direction]} counted, {n_exp} in gt")
    for zone, n_exp in expected.zone_visits.items():
        if abs(visits[zone] - n_exp) > TOLERANCE * n_exp:
            problems.append(f"zone {zone}: {visits[zone]} visits counted, {n_exp} in gt")
    assert not problems, problems
    assert sum(expected.line_counts["walkway"].values()) > 0
