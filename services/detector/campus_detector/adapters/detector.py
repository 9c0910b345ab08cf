"""The ``Detector``: one ONNX model plus the pure pre/post-processing of ``campus_detector.core``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from campus_shared.paths import default_models_dir

from campus_detector.adapters.onnx_model import DEFAULT_ALLOW_SPINNING, load_session
from campus_detector.core.config import DEFAULT_MODEL_FILE, DetectorConfig
from campus_detector.core.detections import Detections
from campus_detector.core.errors import DetectorError
from campus_detector.core.letterbox import Letterbox, LetterboxBuffer
from campus_detector.core.picodet import PICODET_INPUT_HW, decode_picodet, picodet_grid, picodet_preprocess
from campus_detector.core.postprocess import finish_detections
from campus_detector.core.yolox import decode_yolox, yolox_grid

#: Default onnxruntime intra-op threads (the edge boxes have 2-4 cores).
DEFAULT_INTRA_OP_THREADS = 2
#: Default onnxruntime inter-op threads (sequential execution uses one).
DEFAULT_INTER_OP_THREADS = 1


def default_model_path() -> Path:
    """The default model file in the default models folder."""
    return default_models_dir() / DEFAULT_MODEL_FILE


class Detector:
    """Runs a detector model on BGR frames and returns class-filtered, NMS-ed ``Detections``.

    Not thread-safe: one caller at a time (the service runs it in one worker thread).

    Args:
        model_path: the ONNX file; its sha256 is checked against the models table before loading.
        config: decoding and filtering settings; ``config.model_kind`` must match the file.
        intra_op_threads: onnxruntime threads inside one operator.
        inter_op_threads: onnxruntime threads across operators (1 with sequential execution).
        allow_spinning: let onnxruntime's threads busy-wait between operators (see ``session_options``).
    """

    def __init__(
        self,
        model_path: Path | None = None,
        config: DetectorConfig | None = None,
        intra_op_threads: int = DEFAULT_INTRA_OP_THREADS,
        inter_op_threads: int = DEFAULT_INTER_OP_THREADS,
        allow_spinning: bool = DEFAULT_ALLOW_SPINNING,
    ) -> None:
        self.model_path = model_path or default_model_path()
        self.config = config or DetectorConfig()
        if self.config.model_kind == "picodet" and self.config.input_hw != PICODET_INPUT_HW:
            raise DetectorError(f"PicoDet-S has a fixed 416x416 input, got {self.config.input_hw}")
        self._session = load_session(self.model_path, intra_op_threads, inter_op_threads, allow_spinning)
        self._input_name = self._session.get_inputs()[0].name
        self._output_names = [o.name for o in self._session.get_outputs()]
        self._class_ids = np.asarray(sorted(set(self.config.class_ids)), dtype=np.int64)
        self._buffer = LetterboxBuffer(self.config.input_hw)
        if self.config.model_kind == "yolox":
            self._yolox_grid = yolox_grid(self.config.input_hw)
        else:
            self._picodet_grid = picodet_grid(self.config.input_hw)

    def preprocess(
        self, frame_bgr: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.float32], Letterbox | tuple[float, float]]:
        """The model input tensor for a frame and how to map boxes back to the frame.

        For YOLOX the tensor is this detector's reusable buffer (overwritten by the next call).
        """
        if self.config.model_kind == "yolox":
            return self._buffer.fill(frame_bgr)
        ih, iw = self.config.input_hw
        fh, fw = frame_bgr.shape[:2]
        return picodet_preprocess(frame_bgr, self.config.input_hw), (iw / fw, ih / fh)

    def run(self, tensor: npt.NDArray[np.float32]) -> Sequence[npt.NDArray[np.float32]]:
        """Bare ``session.run`` on a prepared input tensor (also used to measure the inference floor)."""
        outputs: list[Any] = self._session.run(self._output_names, {self._input_name: tensor})
        return outputs

    def postprocess(
        self,
        outputs: Sequence[npt.NDArray[np.float32]],
        to_frame: Letterbox | tuple[float, float],
        frame_hw: tuple[int, int],
    ) -> Detections:
        """Decode, threshold, NMS and filter the network outputs into frame-pixel detections."""
        thr = self.config.score_threshold
        if self.config.model_kind == "yolox":
            cands = decode_yolox(outputs[0], self._yolox_grid, thr, self._class_ids)
        else:
            cands = decode_picodet(outputs, self._picodet_grid, thr, self._class_ids)
        return finish_detections(cands, to_frame, frame_hw, self.config)

    def detect(self, frame_bgr: npt.NDArray[np.uint8]) -> Detections:
        """Detections of one ``H x W x 3`` uint8 BGR frame; boxes in that frame's pixels (not modified)."""
        tensor, to_frame = self.preprocess(frame_bgr)
        outputs = self.run(tensor)
        return self.postprocess(outputs, to_frame, (frame_bgr.shape[0], frame_bgr.shape[1]))
