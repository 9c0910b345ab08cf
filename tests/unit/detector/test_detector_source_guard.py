"""Where a config's source may lead the detector (campus_detector.adapters.source_guard), with a resolver
given by the test (no DNS) and files in a temporary media folder."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest
from campus_detector.adapters.source_guard import SourceRefusedError, resolve_source
from campus_detector.settings import DetectorServiceSettings
from campus_shared.config import CameraConfig

ANSWERS = {
    "cam7.campus.example.edu": ["10.20.0.7"],
    "rebind.example.edu": ["10.20.0.8", "127.0.0.1"],
    "meta.example.edu": ["169.254.169.254"],
    "self.example.edu": ["10.9.9.9"],
    "v6.example.edu": ["::1"],
}
OWN = frozenset({"10.9.9.9"})


def _resolve(host: str, port: int) -> Iterable[str]:
    return ANSWERS.get(host, [])


def _own() -> frozenset[str]:
    return OWN


def _settings(**values: Any) -> DetectorServiceSettings:
    return DetectorServiceSettings.model_validate({"camera_id": "cam1", **values})


def _config(**values: Any) -> CameraConfig:
    return CameraConfig.model_validate({"camera_id": "cam1", "name": "Gate", **values})


def _open(config: CameraConfig, settings: DetectorServiceSettings) -> str:
    return resolve_source(config, settings, resolve=_resolve, own=_own).target


@pytest.mark.parametrize(
    ("host", "reason"),
    [
        ("rebind.example.edu", "loopback"),
        ("meta.example.edu", "link-local"),
        ("self.example.edu", "own addresses"),
        ("v6.example.edu", "loopback"),
        ("unknown.example.edu", "no address"),
    ],
)
def test_a_stream_host_that_resolves_to_the_box_is_refused(host: str, reason: str) -> None:
    config = _config(source=f"http://{host}/video.mjpg")
    with pytest.raises(SourceRefusedError, match=reason):
        _open(config, _settings())
    if reason != "no address":  # the tests' and demos' explicit allowance
        assert _open(config, _settings(allow_local_sources=True)) == config.source


def test_a_stream_on_the_camera_network_is_opened() -> None:
    config = _config(source="rtsp://cam7.campus.example.edu:554/live")
    assert _open(config, _settings()) == "rtsp://cam7.campus.example.edu:554/live"


def test_credentials_come_from_the_boxs_secret_file(tmp_path: Path) -> None:
    (tmp_path / "cam1_rtsp").write_text("admin:p@ss:w/rd\n", encoding="utf-8")
    config = _config(source="rtsp://cam7.campus.example.edu:554/live", source_secret="cam1_rtsp")
    spec = resolve_source(config, _settings(source_secrets_dir=tmp_path), resolve=_resolve, own=_own)
    assert spec.target == "rtsp://admin:p%40ss%3Aw%2Frd@cam7.campus.example.edu:554/live"
    assert "p@ss" not in spec.shown
    assert "admin" not in spec.shown
    missing = _config(source="rtsp://cam7.campus.example.edu/live", source_secret="cam9_rtsp")
    with pytest.raises(SourceRefusedError, match="cam9_rtsp") as info:
        _open(missing, _settings(source_secrets_dir=tmp_path))
    assert "p@ss" not in str(info.value)
    with pytest.raises(SourceRefusedError, match="no source secrets folder"):
        _open(config, _settings())


def test_media_files_stay_inside_the_media_folder(tmp_path: Path) -> None:
    media = tmp_path / "media"
    (media / "pets09").mkdir(parents=True)
    clip = media / "pets09" / "clip.avi"
    clip.write_bytes(b"not really a video")
    (tmp_path / "secret.txt").write_text("x", encoding="utf-8")
    (media / "escape.avi").symlink_to(tmp_path / "secret.txt")
    assert _open(_config(source="pets09/clip.avi"), _settings(media_dir=media)) == str(clip.resolve())
    with pytest.raises(SourceRefusedError, match="leads out of the media folder"):
        _open(_config(source="escape.avi"), _settings(media_dir=media))
    with pytest.raises(SourceRefusedError, match="is not in"):
        _open(_config(source="pets09/missing.avi"), _settings(media_dir=media))
    with pytest.raises(SourceRefusedError, match="no media folder"):
        _open(_config(source="pets09/clip.avi"), _settings())


def test_the_boxs_own_setting_and_devices() -> None:
    assert (
        _open(_config(source="rtsp://cam7.campus.example.edu/x"), _settings(source="/data/a.avi"))
        == "/data/a.avi"
    )
    assert _open(_config(source="0"), _settings()) == "0"
    with pytest.raises(SourceRefusedError, match="no video source"):
        _open(_config(), _settings())
