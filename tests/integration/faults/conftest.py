"""Fixtures of the fault tests: the service processes a test starts (stopped after it) and the fake MJPEG
cameras it serves (closed after it)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.integration.faults.cameras import MjpegCamera, StreamPlan
from tests.integration.faults.procs import Processes


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    yield procs
    procs.stop_all()


@pytest.fixture
def camera_factory() -> Iterator[Callable[[list[StreamPlan]], MjpegCamera]]:
    cameras: list[MjpegCamera] = []

    def make(plans: list[StreamPlan]) -> MjpegCamera:
        cameras.append(MjpegCamera(plans))
        return cameras[-1]

    yield make
    for camera in cameras:
        camera.close()
