"""The detector -> tracker offline pipeline on a slice of PETS09 (boxes in original pixels, checked vs gt)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from campus_shared.geometry import iou_xyxy, xywh_to_xyxy
from campus_tools.detect import main as offline_main
from campus_tools.pipeline import PipelineSettings, main, run_pipeline, tracker_config_with

FRAMES = 25


def _gt_recall(result: npt.NDArray[np.float64], gt: npt.NDArray[np.float64], frames: range) -> float:
    found = total = 0
    for f in frames:
        g = gt[(gt[:, 0] == f) & (gt[:, 6] == 1)][:, 2:6]
        r = result[result[:, 0] == f][:, 2:6]
        total += len(g)
        if len(g) and len(r):
            found += int(np.count_nonzero(iou_xyxy(xywh_to_xyxy(g), xywh_to_xyxy(r)).max(axis=1) >= 0.5))
    return found / total


@pytest.mark.parametrize("resize_wh", [None, (640, 360)])
def test_pipeline_tracks_match_gt_in_original_pixels(
    tmp_path: Path, models_dir: Path, pets09_dir: Path, resize_wh: tuple[int, int] | None
) -> None:
    out = tmp_path / "out" / "PETS09-S2L1.txt"
    settings = PipelineSettings(
        source=pets09_dir / "vtest.avi",
        seqinfo=pets09_dir / "seqinfo.ini",
        out=out,
        model_path=models_dir / "yolox_nano_dynamic_hw.onnx",
        input_hw=(384, 640) if resize_wh else (576, 768),
        resize_wh=resize_wh,
        max_frames=FRAMES,
        threads=1,
    )
    result = run_pipeline(settings)
    assert result.frames == FRAMES
    assert result.frame_intervals_s.shape == (FRAMES,)
    assert result.peak_rss_mb > 0
    rows = np.loadtxt(out, delimiter=",", ndmin=2)
    assert rows.shape[0] == result.rows > 0
    assert rows[:, 0].min() >= 1  # 1-based frames
    assert rows[:, 0].max() <= FRAMES
    for f in np.unique(rows[:, 0]):
        ids = rows[rows[:, 0] == f, 1]
        assert len(ids) == len(np.unique(ids)), f"duplicate id in frame {f}"
    # Boxes are in the 768x576 original frame even when detection ran on 640x360.
    assert rows[:, 2].max() + rows[:, 4].max() > 640
    gt = np.loadtxt(pets09_dir / "gt" / "gt.txt", delimiter=",")
    assert _gt_recall(rows, gt, range(5, FRAMES + 1)) >= 0.7


def test_pipeline_cli_json_and_tracker_config(
    tmp_path: Path, models_dir: Path, pets09_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "tracker.json"
    cfg.write_text(json.dumps({"min_box_frac": 0.001}), encoding="utf-8")
    assert tracker_config_with(cfg).min_box_frac == 0.001
    code = main(
        [
            "--source", str(pets09_dir / "vtest.avi"), "--seqinfo", str(pets09_dir / "seqinfo.ini"),
            "--out", str(tmp_path / "o.txt"), "--max-frames", "12", "--models-dir", str(models_dir),
            "--threads", "1", "--tracker-config", str(cfg), "--json", "--quiet", "--measure-floor", "3",
        ]
    )  # fmt: skip
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["frames"] == 12
    assert summary["session_floor_ms"] > 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"min_box_aera": 1.0}), encoding="utf-8")
    assert main(["--source", "x", "--seqinfo", "y", "--out", "z", "--tracker-config", str(bad)]) == 2
    assert "min_box_aera" in capsys.readouterr().err


def test_offline_detector_writes_mot_rows(
    tmp_path: Path, models_dir: Path, test_images_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    img1 = tmp_path / "SEQ" / "img1"
    img1.mkdir(parents=True)
    for i in range(3):
        shutil.copyfile(test_images_dir / "vtest_f0100.jpg", img1 / f"{i + 1:06d}.jpg")
    out = tmp_path / "det" / "det.txt"
    code = offline_main(
        ["--source", str(img1), "--out", str(out), "--models-dir", str(models_dir), "--input-size", "416x416",
         "--conf", "0.3", "--threads", "1", "--quiet"]
    )  # fmt: skip
    assert code == 0
    rows = np.loadtxt(out, delimiter=",", ndmin=2)
    assert rows.shape[1] == 10
    assert set(rows[:, 0].astype(int).tolist()) == {1, 2, 3}
    assert np.all(rows[:, 1] == -1)
    assert np.all(rows[:, 6] >= 0.3)
    assert 7 * 3 <= rows.shape[0] <= 8 * 3
    assert "3 frames" in capsys.readouterr().out
    assert offline_main(["--source", str(tmp_path / "nope.avi"), "--out", str(out), "--quiet"]) == 2


def test_warp_to_original_maps_points_consistently() -> None:
    from campus_tools.pipeline import warp_to_original

    small = np.array([[0.99, -0.05, 3.0], [0.05, 0.99, -2.0]])
    orig = warp_to_original(small, (360, 640), (576, 768))
    s = np.array([768 / 640, 576 / 360])
    p_small = np.array([100.0, 50.0])
    moved_small = small[:, :2] @ p_small + small[:, 2]
    moved_orig = orig[:, :2] @ (p_small * s) + orig[:, 2]
    np.testing.assert_allclose(moved_orig, moved_small * s)


def test_the_pipeline_runs_what_a_default_camera_runs(tmp_path: Path) -> None:
    # one source of defaults: no preset of the pipeline's own
    from campus_detector.app import detector_config_for
    from campus_shared.config import CameraConfig
    from campus_tools.detect import OFFLINE_SCORE_THRESHOLD
    from campus_tools.pipeline import camera_for
    from campus_tracker.core.camera import tracker_config_from

    camera = CameraConfig(camera_id="cam1", name="any")
    settings = PipelineSettings(Path("v.avi"), Path("s.ini"), Path("o.txt"), Path("m.onnx"))
    deployed = detector_config_for(camera)
    assert (settings.input_hw, settings.score_threshold, settings.nms_iou) == (
        deployed.input_hw,
        deployed.score_threshold,
        deployed.nms_iou,
    )
    assert settings.tracker == tracker_config_from(camera.tracker)
    assert deployed.score_threshold == OFFLINE_SCORE_THRESHOLD
    # --scene: that camera's detector and tracker sections
    scene = tmp_path / "scene.json"
    scene.write_text(
        json.dumps(
            {
                "camera_id": "cam2",
                "name": "other",
                "detector": {"conf_thres": 0.33},
                "tracker": {"track_buffer_s": 4.0},
            }
        ),
        encoding="utf-8",
    )
    other = camera_for(scene)
    assert other.detector.conf_thres == 0.33
    assert tracker_config_with(None, other).track_buffer_s == 4.0
