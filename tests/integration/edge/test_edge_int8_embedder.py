"""The int8 embedder end to end (issue 15 Build 5): ``campus_tools.quantize`` builds it in this session from
the shared fp32 model (into a temporary model cache); the detector service and the offline pipeline both
load it for a camera with ``embedding_precision: int8`` and a handoff line, and write the same tracks, row
for row."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_detector.adapters.embedder import Embedder
from campus_detector.app import DetectorService
from campus_detector.embedding import embedder_file_for, open_embedder
from campus_detector.settings import DetectorServiceSettings
from campus_shared.assets import int8_file_for, sidecar_path, verify_derived_model
from campus_shared.config import CameraConfig
from campus_shared.paths import default_data_dir, default_models_dir
from campus_tools.embedcheck import load_crops
from campus_tools.pipeline import camera_for
from campus_tools.quantize import build_int8

from tests.support.edge_runs import PETS, run_both
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

HANDOFF_SCENE = Path(__file__).resolve().parents[2] / "scenes" / "pets09_handoff.json"
FRAMES = 40
OSNET = "osnet_x0_25_msmt17.onnx"


@pytest.fixture(scope="module")
def int8_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model cache holding the int8 OSNet, built now from ../shared/models (a few seconds)."""
    cache = tmp_path_factory.mktemp("model-cache")
    built = build_int8(default_models_dir(), default_data_dir(), cache, calibration_limit=64)
    assert built.path == cache / int8_file_for(OSNET)
    assert sidecar_path(built.path).is_file()
    assert built.crops == 64
    return cache


def _int8_camera() -> CameraConfig:
    camera = camera_for(HANDOFF_SCENE)
    detector = camera.detector.model_copy(update={"embedding_precision": "int8"})
    return CameraConfig.model_validate({**camera.model_dump(), "detector": detector.model_dump()})


def test_the_int8_model_is_checked_and_embeds_like_fp32(int8_cache: Path) -> None:
    record = verify_derived_model(int8_cache / int8_file_for(OSNET))
    assert record.source == OSNET
    chosen = embedder_file_for(_int8_camera(), int8_cache)
    assert chosen is not None
    assert (chosen.precision, chosen.in_cache, chosen.fallback) == ("int8", True, None)
    int8 = open_embedder(_int8_camera(), default_models_dir(), cache_dir=int8_cache)
    assert int8 is not None
    assert int8.info.precision == "int8"
    assert int8.info.model == OSNET  # the vectors' space goes on the wire
    crops = load_crops(default_data_dir())
    images = list(crops.query[::15])
    fp32 = Embedder(default_models_dir() / OSNET).embed_images(images)
    quant = int8.embed_images(images)
    cosine = np.sum(fp32 * quant, axis=1)
    assert float(np.median(cosine)) > 0.95, cosine
    assert float(cosine.min()) > 0.85, cosine


def test_deployed_and_offline_int8_cameras_write_the_same_tracks(
    int8_cache: Path, mosquitto: Mosquitto, topic_prefix: str, tmp_path: Path
) -> None:
    runs = run_both(
        mqtt_port=mosquitto.port,
        topic_root=topic_prefix,
        out_dir=tmp_path,
        frames=FRAMES,
        camera=_int8_camera(),
        model_cache_dir=int8_cache,
    )
    assert runs.offline.embeddings > FRAMES, f"only {runs.offline.embeddings} embeddings"
    assert runs.deployed_rows, "the deployed camera published no tracks"
    assert runs.deployed_rows == runs.offline_rows


def test_the_detector_status_says_which_precision_runs(int8_cache: Path, tmp_path: Path) -> None:
    camera = _int8_camera()
    config = tmp_path / "camera.json"
    config.write_text(camera.model_dump_json(), encoding="utf-8")
    common: dict[str, Any] = {
        "camera_id": camera.camera_id,
        "config_file": config,
        "source": str(PETS / "vtest.avi"),
        "intra_op_threads": 1,
    }
    built = DetectorService(DetectorServiceSettings(**common, model_cache_dir=int8_cache))
    assert built.status_fields().stats["embedder_int8"] == 1.0
    missing = DetectorService(DetectorServiceSettings(**common, model_cache_dir=tmp_path / "empty"))
    assert missing.status_fields().stats["embedder_int8"] == 0.0
    assert missing.worker.embedder is not None, "a missing int8 file runs fp32, not nothing"
