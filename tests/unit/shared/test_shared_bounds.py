"""The bounds table and the camera-source allow-list (campus_shared.bounds, campus_shared.sources)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from campus_shared import bounds
from campus_shared.assets import MODELS
from campus_shared.config import CameraConfig, DetectorSettings
from campus_shared.sources import address_problem, source_kind, source_problem
from pydantic import ValidationError

BASE = {"camera_id": "cam1", "name": "Gate"}


def _paths(document: dict[str, Any]) -> list[str]:
    with pytest.raises(ValidationError) as info:
        CameraConfig.model_validate({**BASE, **document})
    return [
        ".".join(str(p) for p in e["loc"] if p not in ("seed", "homography")) for e in info.value.errors()
    ]


def test_every_shipped_model_is_in_the_bounds_table() -> None:
    for asset in MODELS:
        assert (asset.file in bounds.DETECTOR_MODELS) != (asset.file in bounds.EMBEDDING_MODELS), asset.file


@pytest.mark.parametrize(
    ("document", "field"),
    [
        ({"detector": {"classes": [10**40]}}, "detector.classes.0"),
        ({"detector": {"classes": [80]}}, "detector.classes.0"),
        ({"detector": {"classes": []}}, "detector.classes"),
        ({"detector": {"classes": [0, 0]}}, "detector.classes"),
        ({"detector": {"classes": list(range(100_000))}}, "detector.classes"),
        ({"detector": {"input_size_hw": [32000, 32000]}}, "detector.input_size_hw.0"),
        ({"detector": {"input_size_hw": [32, 640]}}, "detector.input_size_hw.0"),
        ({"detector": {"input_size_hw": [640, 650]}}, "detector.input_size_hw.1"),
        ({"detector": {"model": "../../etc/passwd"}}, "detector.model"),
        ({"detector": {"embedding_model": "/etc/shadow"}}, "detector.embedding_model"),
        ({"frame_size_px": [-640, 480]}, "frame_size_px.0"),
        ({"frame_size_px": [1280, 10**12]}, "frame_size_px.1"),
        ({"broker_host": "b" * 500_000}, "broker_host"),
        ({"revision": 2**63}, "revision"),
        ({"map_calibration": {"method": "seed", "angle_deg": math.nan}}, "map_calibration.angle_deg"),
        ({"map_calibration": {"method": "seed", "offset": [math.inf, 0]}}, "map_calibration.offset.0"),
        ({"map_calibration": {"method": "seed", "scale": [1e308, 1.0]}}, "map_calibration.scale.0"),
        ({"tracker": {"min_box_area": math.inf}}, "tracker.min_box_area"),
        ({"tracker": {"std_weight_velocity": -math.inf}}, "tracker.std_weight_velocity"),
        ({"reid": {"max_travel_s": 1e300}}, "reid.max_travel_s"),
    ],
)
def test_configs_out_of_bounds_are_refused_at_the_field(document: dict[str, Any], field: str) -> None:
    paths = _paths(document)
    assert field in paths
    assert len(paths) <= 2, "one problem per field, not one per list item"


def test_classes_are_checked_against_the_models_class_count() -> None:
    assert DetectorSettings(model="picodet_s_416_coco.onnx", classes=(0, 79)).classes == (0, 79)
    assert bounds.classes_problem([79], "yolox_nano_dynamic_hw.onnx") is None
    problem = bounds.classes_problem([80], "yolox_nano_dynamic_hw.onnx")
    assert problem is not None
    assert "80 classes" in problem


def test_fixed_input_models_run_at_their_own_size() -> None:
    assert DetectorSettings(model="yolox_nano_416x416.onnx").effective_input_hw == (416, 416)
    assert DetectorSettings(input_size_hw=(384, 640)).effective_input_hw == (384, 640)


REFUSED = [
    "file:///etc/passwd",
    "concat:/media/a.avi|/etc/passwd",
    "subfile,,start,0,end,1000,,:/etc/passwd",
    "gopher://10.0.0.5/",
    "http://127.0.0.1:8080/admin",
    "http://127.1/",
    "http://2130706433/",
    "http://0x7f.1/",
    "http://[::1]:8080/",
    "http://[::ffff:127.0.0.1]/",
    "http://0.0.0.0/",
    "http://169.254.169.254/latest/meta-data/",
    "http://localhost:6379/",
    "rtsp://cam.localhost/",
    "rtsp://admin:hunter2@10.0.0.5:554/stream1",
    "rtsp://admin@10.0.0.5/",
    "http://10.0.0.5/video.cgi?user=admin&pwd=x",
    "http://10.0.0.5:99999/",
    "rtsp:///nohost",
    "../../etc/passwd",
    "media/../../etc/passwd",
    "/etc/passwd",
    ".hidden/x.avi",
    "a//b.avi",
    "rtsp://10.0.0.5/stream\r\nInjected: header",
    "64",
    "x" * 2000,
]
ACCEPTED = [
    ("", "none"),
    ("0", "device"),
    ("63", "device"),
    ("rtsp://10.0.0.5:554/stream1", "url"),
    ("rtsps://cam7.campus.example.edu/live", "url"),
    ("https://cam8.campus.example.edu/video.mjpg", "url"),
    ("http://[2001:db8::5]/video", "url"),
    ("pets09/vtest.avi", "file"),
    ("my clips/gate 1.mp4", "file"),
]


@pytest.mark.parametrize("source", REFUSED)
def test_sources_outside_the_allow_list_are_refused(source: str) -> None:
    assert source_problem(source) is not None
    assert "source" in _paths({"source": source})


@pytest.mark.parametrize(("source", "kind"), ACCEPTED)
def test_streams_devices_and_media_files_are_allowed(source: str, kind: str) -> None:
    assert source_problem(source) is None
    assert source_kind(source) == kind
    assert CameraConfig.model_validate({**BASE, "source": source}).source == source


def test_address_rules_of_the_detector() -> None:
    for bad in (
        "127.0.0.1",
        "::1",
        "169.254.169.254",
        "fe80::1%eth0",
        "0.0.0.0",
        "224.0.0.1",
        "::ffff:127.0.0.2",
    ):
        assert address_problem(bad) is not None, bad
    for good in ("10.0.0.5", "192.168.1.20", "2001:db8::5", "93.184.216.34"):
        assert address_problem(good) is None, good
    assert address_problem("not-an-ip") is not None


def test_a_source_secret_is_a_name_and_goes_with_a_stream() -> None:
    ok = CameraConfig.model_validate({**BASE, "source": "rtsp://10.0.0.5/s", "source_secret": "cam1_rtsp"})
    assert ok.source_secret == "cam1_rtsp"
    assert "source_secret" in _paths({"source": "0", "source_secret": "cam1_rtsp"})
    for bad in ("../etc/passwd", "a/b", "x" * 100, "user:pass"):
        assert "source_secret" in _paths({"source": "rtsp://10.0.0.5/s", "source_secret": bad})
