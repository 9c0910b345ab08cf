"""``python -m campus_detector``: the edge detector service (see ``--help``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from campus_shared.assets import AssetError, verify_model
from campus_shared.errors import CampusError
from campus_shared.runtime import service_main

from campus_detector.app import DetectorService, load_initial_config
from campus_detector.settings import DetectorServiceSettings


def _check(settings: DetectorServiceSettings) -> list[str]:
    try:
        config = load_initial_config(settings)
    except CampusError as exc:
        return [str(exc)]
    problems = []
    models = [config.detector.model]
    if config.detector.max_embeddings_per_frame > 0:
        models.append(config.detector.embedding_model)
    for model in models:
        try:
            verify_model(settings.models_dir / model)
        except (AssetError, CampusError) as exc:
            problems.append(str(exc))
    spec = settings.source.get_secret_value() if settings.source is not None else config.source
    if not spec:
        problems.append("no video source: set CAMPUS_DETECTOR_SOURCE or the camera config's source")
    elif (problem := _file_source_problem(spec)) is not None:
        problems.append(problem)
    return problems


def _file_source_problem(spec: str) -> str | None:
    """Why a file or folder source cannot be read (None: it can, or the source is a stream or camera index,
    which only a connection can check)."""
    if spec.isdigit() or "://" in spec:
        return None
    path = Path(spec)
    if not path.exists():
        return f"video source {spec} not found (CAMPUS_DETECTOR_SOURCE or the camera config's source)"
    if path.is_file() and not os.access(path, os.R_OK):
        return f"video source {spec} is not readable by this user"
    return None


def main() -> int:
    return service_main(
        "detector",
        "Edge detector: reads a camera, detects people and carried objects, publishes detections.",
        DetectorServiceSettings,
        DetectorService,
        _check,
    )


if __name__ == "__main__":
    sys.exit(main())
