"""The annotated preview (``--render``): what is drawn, and the pipeline writing it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from campus_shared.config import CameraConfig
from campus_shared.paths import default_data_dir
from campus_tools.pipeline import main
from campus_tools.render import CROWDED_BGR, Overlay, PreviewWriter, annotate, id_colour

SCENE = CameraConfig.model_validate(
    {
        "camera_id": "cam1",
        "name": "cam1",
        "zones": [{"name": "yard", "polygon": [[0.5, 0.1], [0.9, 0.1], [0.9, 0.9], [0.5, 0.9]]}],
        "lines": [{"name": "gate", "start": [0.3, 0.95], "end": [0.3, 0.05]}],
    }
)


def _overlay(crowded: frozenset[str] = frozenset()) -> Overlay:
    return Overlay(
        frame=7,
        boxes_xyxy_px=np.array([[20.0, 30.0, 60.0, 110.0]]),
        track_ids=np.array([3], dtype=np.int64),
        zone_people={"yard": 2},
        crowded=crowded,
        line_counts={"gate": {"left_to_right": 4, "right_to_left": 1}},
    )


def test_annotate_draws_tracks_zones_and_lines_on_a_copy() -> None:
    image = np.zeros((240, 320, 3), dtype=np.uint8)
    out = annotate(image, _overlay(), SCENE)
    assert not image.any(), "the input is not drawn on"
    assert tuple(out[70, 20].tolist()) == id_colour(3), "the box's left edge in the id's colour"
    assert out[120, 160].any(), "the zone's left edge (x = 0.5)"
    assert out[120, 96].any(), "the line (x = 0.3)"
    crowded = annotate(image, _overlay(frozenset({"yard"})), SCENE)
    b, g, r = crowded[120, 160].tolist()
    assert r > 200
    assert b < 50
    assert g < 50, "a crowded zone is drawn red (anti-aliased edge)"
    assert CROWDED_BGR == (0, 0, 255)


def test_preview_writer_writes_a_readable_video(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "preview.mp4"
    with PreviewWriter(path, 10.0, SCENE) as writer:
        for _ in range(5):
            writer.write(np.full((240, 320, 3), 80, dtype=np.uint8), _overlay())
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened()
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    assert (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)), int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (
        320,
        240,
    )
    capture.release()


def test_pipeline_renders_a_preview_of_the_scene(
    tmp_path: Path, models_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pets09 = default_data_dir() / "pets09_s2l1"
    scene = Path(__file__).resolve().parents[2] / "scenes" / "pets09_walkway.json"
    out = tmp_path / "preview.mp4"
    code = main(
        [
            "--source", str(pets09 / "vtest.avi"), "--seqinfo", str(pets09 / "seqinfo.ini"),
            "--out", str(tmp_path / "t.txt"), "--models-dir", str(models_dir), "--threads", "1",
            "--max-frames", "8", "--scene", str(scene), "--render", str(out), "--json", "--quiet",
        ]
    )  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"preview: 8 frames -> {out}" in captured.err
    assert json.loads(captured.out.strip().splitlines()[-1])["frames"] == 8
    capture = cv2.VideoCapture(str(out))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 8
    assert abs(capture.get(cv2.CAP_PROP_FPS) - 7.0) < 0.01, "the run's frame rate (seqinfo)"
    capture.release()
