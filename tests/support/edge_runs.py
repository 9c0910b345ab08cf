"""One camera run twice, as deployed and offline: the set-up the edge integration tests share.

The detector and tracker services on a real broker (``campus_tools.deployed``) and the offline pipeline
(``campus_tools.pipeline``) run the same camera config on the same PETS09 prefix; the tests compare what
both wrote.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
from campus_shared.config import CameraConfig
from campus_shared.paths import default_data_dir
from campus_tools.deployed import DeployedSettings, run_deployed
from campus_tools.detect import resolve_model
from campus_tools.pipeline import DEFAULT_CAMERA, PipelineResult, PipelineSettings, run_pipeline

PETS = default_data_dir() / "pets09_s2l1"


def pets_file(*parts: str) -> Path:
    """A PETS09 file, or the test fails naming where it looked."""
    path = PETS.joinpath(*parts)
    if not path.exists():
        pytest.fail(f"PETS09 data not found: looked for {path} (set up ../shared/data)")
    return path


@dataclass(frozen=True, slots=True)
class TwoRuns:
    """What the deployed camera and the offline pipeline wrote for one camera config."""

    deployed_out: Path
    offline_out: Path
    offline: PipelineResult

    @property
    def deployed_rows(self) -> list[str]:
        return self.deployed_out.read_text(encoding="utf-8").splitlines()

    @property
    def offline_rows(self) -> list[str]:
        return self.offline_out.read_text(encoding="utf-8").splitlines()


def run_both(
    *,
    mqtt_port: int,
    topic_root: str,
    out_dir: Path,
    frames: int,
    camera: CameraConfig = DEFAULT_CAMERA,
    model_cache_dir: Path | None = None,
) -> TwoRuns:
    """Run ``camera`` deployed at 7 fps and offline on the first ``frames``.

    Fails the test when a frame's tracks never came off the tracks topic (the issue's "no frame dropped").
    """
    video, seqinfo = pets_file("vtest.avi"), pets_file("seqinfo.ini")
    deployed_out, offline_out = out_dir / "deployed.txt", out_dir / "offline.txt"
    result = run_deployed(
        DeployedSettings(
            source=video,
            out=deployed_out,
            mqtt_port=mqtt_port,
            fps=7.0,
            max_frames=frames,
            topic_root=topic_root,
            camera=camera,
            model_cache_dir=model_cache_dir,
        )
    )
    assert result.frames_received == frames, f"{result.dropped} frames' tracks never came off the topic"
    offline = run_pipeline(
        PipelineSettings(
            source=video,
            seqinfo=seqinfo,
            out=offline_out,
            model_path=resolve_model(camera.detector.model, None),
            max_frames=frames,
            camera=camera,
            model_cache_dir=model_cache_dir,
        )
    )
    return TwoRuns(deployed_out, offline_out, offline)
