"""Detector service settings (environment prefix ``CAMPUS_DETECTOR_``)."""

from __future__ import annotations

from pathlib import Path

from campus_shared.paths import default_model_cache_dir, default_models_dir
from campus_shared.redaction import SecretUrl
from campus_shared.runtime import ServiceSettings
from pydantic import Field, field_validator
from pydantic_settings import SettingsConfigDict

from campus_detector.adapters.onnx_model import DEFAULT_ALLOW_SPINNING


class DetectorServiceSettings(ServiceSettings):
    """Settings of ``python -m campus_detector``."""

    model_config = SettingsConfigDict(
        env_prefix="CAMPUS_DETECTOR_", env_nested_delimiter="__", extra="forbid", frozen=True
    )

    camera_id: str = Field(
        "cam1", pattern=r"^[a-z0-9][a-z0-9_-]{0,62}$", description="the camera this box serves"
    )
    source: SecretUrl | None = Field(
        None,
        description="video source; overrides the camera config's source (shown with its password masked)",
    )
    media_dir: Path | None = Field(
        None,
        description="folder of the video files a camera config may name (relative paths inside it); "
        "None: a config cannot name a file",
    )
    source_secrets_dir: Path | None = Field(
        None,
        description="folder of stream credentials, one file per secret name holding user:password, for a "
        "config's source_secret",
    )
    allow_local_sources: bool = Field(
        False,
        description="let a config's stream URL lead to loopback, link-local or the box's own addresses "
        "(tests, demos on one machine); off in production (SSRF)",
    )
    models_dir: Path = Field(default_factory=default_models_dir, description="folder of the ONNX models")
    model_cache_dir: Path = Field(
        default_factory=default_model_cache_dir,
        description="folder of the models built on the box (the int8 OSNet of `make models-int8`, each "
        "with its sha256 sidecar); default $CAMPUS_MODEL_CACHE or ~/.cache/campustrack/models",
    )
    config_file: Path | None = Field(
        None, description="CameraConfig JSON used until the config service sends one"
    )
    realtime: bool = Field(
        True, description="pace file sources at their frame rate (False: as fast as possible)"
    )
    source_fps: float | None = Field(None, gt=0, description="override the source's frame rate")
    resize_wh: tuple[int, int] | None = Field(None, description="scale frames to this width, height first")
    crop_cols: tuple[int, int] | None = Field(
        None, description="keep only pixel columns START:END of each (resized) frame: virtual cameras"
    )
    intra_op_threads: int = Field(2, ge=1, le=64, description="onnxruntime threads inside an operator")
    inter_op_threads: int = Field(1, ge=1, le=64, description="onnxruntime threads across operators")
    allow_spinning: bool = Field(
        DEFAULT_ALLOW_SPINNING,
        description="let onnxruntime's threads busy-wait between operators (off: they sleep and leave the "
        "box's shared cores to the reader, embedder and tracker; on can help a box that runs nothing else)",
    )
    max_frames: int | None = Field(None, ge=1, description="stop after this many frames (tests, demos)")
    stop_at_end: bool = Field(True, description="end the service when a file source ends")
    loop: bool = Field(
        False, description="play a file source again when it ends (or after max_frames of it): the demo"
    )

    @field_validator("crop_cols", mode="before")
    @classmethod
    def _parse_cols(cls, value: object) -> object:
        if isinstance(value, str) and ":" in value:
            start, end = value.split(":", 1)
            return (int(start), int(end))
        return value

    @field_validator("crop_cols")
    @classmethod
    def _check_cols(cls, value: tuple[int, int] | None) -> tuple[int, int] | None:
        if value is not None and not 0 <= value[0] < value[1]:
            raise ValueError(f"crop_cols must be START:END with 0 <= START < END, got {value}")
        return value
