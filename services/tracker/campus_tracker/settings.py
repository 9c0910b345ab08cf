"""Tracker service settings (environment prefix ``CAMPUS_TRACKER_``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from campus_shared.runtime import ServiceSettings
from pydantic import Field, field_validator
from pydantic_settings import NoDecode, SettingsConfigDict


class TrackerServiceSettings(ServiceSettings):
    """Settings of ``python -m campus_tracker``."""

    model_config = SettingsConfigDict(
        env_prefix="CAMPUS_TRACKER_", env_nested_delimiter="__", extra="forbid", frozen=True
    )

    cameras: Annotated[tuple[str, ...], NoDecode] = Field(
        ("cam1",), description="comma-separated camera ids this process tracks"
    )
    config_dir: Path | None = Field(
        None, description="folder of <camera>.json CameraConfig files used until the config service sends one"
    )
    summary_s: float = Field(
        60.0, ge=0.0, description="log a one-line summary per camera this often, seconds (0: never)"
    )

    @field_validator("cameras", mode="before")
    @classmethod
    def _split(cls, value: Any) -> Any:
        if isinstance(value, str):
            return tuple(part.strip() for part in value.split(",") if part.strip())
        return value
