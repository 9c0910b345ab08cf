"""A missing or altered model file stops the detector with the file, the folder and the expected sha256."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from campus_detector.adapters.detector import Detector
from campus_detector.adapters.onnx_model import load_session
from campus_detector.core.errors import DetectorError
from campus_shared.assets import MODELS, AssetError, install_models, model_asset, verify_model

YOLOX = "yolox_nano_dynamic_hw.onnx"


def test_missing_model_names_file_folder_and_sha(tmp_path: Path) -> None:
    expected = model_asset(YOLOX).sha256
    with pytest.raises(DetectorError) as info:
        Detector(tmp_path / YOLOX)
    text = str(info.value)
    assert YOLOX in text
    assert str(tmp_path.resolve()) in text
    assert expected in text
    assert isinstance(info.value.__cause__, AssetError)


def test_altered_model_names_file_folder_and_sha(tmp_path: Path, models_dir: Path) -> None:
    bad = tmp_path / YOLOX
    data = bytearray((models_dir / YOLOX).read_bytes())
    data[len(data) // 2] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(DetectorError) as info:
        load_session(bad)
    text = str(info.value)
    assert "altered" in text
    assert YOLOX in text
    assert str(tmp_path.resolve()) in text
    assert model_asset(YOLOX).sha256 in text


def test_unknown_model_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "mystery.onnx").write_bytes(b"x")
    with pytest.raises(AssetError, match="unknown model file"):
        verify_model(tmp_path / "mystery.onnx")


def test_shared_models_match_the_table(models_dir: Path) -> None:
    for asset in MODELS:
        assert verify_model(models_dir / asset.file) == asset


def test_install_models_copies_and_refuses_altered_source(tmp_path: Path, models_dir: Path) -> None:
    dest = tmp_path / "models"
    written = install_models(models_dir, dest)
    assert {p.name for p in written} >= {a.file for a in MODELS}
    src = tmp_path / "src"
    shutil.copytree(dest, src)
    (src / YOLOX).write_bytes(b"not a model")
    with pytest.raises(AssetError, match=YOLOX):
        install_models(src, tmp_path / "dest2")
    assert not (tmp_path / "dest2" / YOLOX).exists()


def test_session_options_latency_settings() -> None:
    import onnxruntime as ort
    from campus_detector.adapters.onnx_model import session_options

    opts = session_options(2, 1, allow_spinning=False)
    assert opts.intra_op_num_threads == 2
    assert opts.inter_op_num_threads == 1
    assert opts.execution_mode == ort.ExecutionMode.ORT_SEQUENTIAL
    assert opts.graph_optimization_level == ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    assert opts.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    # the services' and tools' default: threads sleep between operators
    default = session_options(2, 1)
    assert default.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    assert default.get_session_config_entry("session.inter_op.allow_spinning") == "0"
    spinning = session_options(2, 1, allow_spinning=True)
    with pytest.raises(RuntimeError, match="does not have configuration"):  # onnxruntime's default: spin
        spinning.get_session_config_entry("session.intra_op.allow_spinning")
    with pytest.raises(DetectorError, match="thread counts"):
        session_options(0, 1)
