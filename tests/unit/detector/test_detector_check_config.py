"""``python -m campus_detector --check-config`` (and the start-up check): the source and model files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from campus_detector.__main__ import _check, _file_source_problem
from campus_detector.settings import DetectorServiceSettings


def test_a_missing_file_source_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "cam.mp4"
    problem = _file_source_problem(str(missing))
    assert problem is not None
    assert str(missing) in problem
    assert "not found" in problem
    clip = tmp_path / "clip.mp4"
    clip.write_bytes(b"x")
    assert _file_source_problem(str(clip)) is None
    assert _file_source_problem(str(tmp_path)) is None, "an image folder"
    assert _file_source_problem("rtsp://camera.local/stream") is None, "a stream is checked by connecting"
    assert _file_source_problem("0") is None, "a camera index"


def test_check_names_the_missing_source_and_model(
    tmp_path: Path, models_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for key in [k for k in os.environ if k.startswith("CAMPUS_DETECTOR_")]:
        monkeypatch.delenv(key)
    missing = tmp_path / "gone.mp4"
    ok = DetectorServiceSettings(source=str(missing), models_dir=models_dir)
    assert _check(ok) == [
        f"video source {missing} not found (CAMPUS_DETECTOR_SOURCE or the camera config's source)"
    ]
    no_models = DetectorServiceSettings(source=str(missing), models_dir=tmp_path)
    problems = _check(no_models)
    assert len(problems) >= 2
    assert any(str(tmp_path) in p for p in problems[:-1]), problems
