"""Loading a sha256-checked ONNX model into an onnxruntime session tuned for latency."""

from __future__ import annotations

from pathlib import Path

import onnxruntime as ort
from campus_shared.assets import AssetError, verify_model_file

from campus_detector.core.errors import DetectorError

#: onnxruntime log level for session creation: 3 = errors only (PicoDet's graph warns once per initializer).
ORT_LOG_SEVERITY_ERROR = 3
#: Whether onnxruntime's worker threads busy-wait between operators, for every session the services and
#: tools open unless told otherwise: off. An edge box's few cores are shared by the frame reader, the
#: embedder thread, the tracker process and the broker; spinning threads take CPU from them while they
#: wait. Measured on PETS09 at the edge setting (2 threads, this 2-core VM, interleaved, 3 runs each):
#: without spinning 55.1 FPS without embeddings and 40.0 with them, spinning 51.2 and 36.4, and the
#: spinning runs scattered more (39-62 FPS). ``CAMPUS_DETECTOR_ALLOW_SPINNING`` / ``--spinning`` turn it on.
DEFAULT_ALLOW_SPINNING = False


def session_options(
    intra_op_threads: int, inter_op_threads: int, allow_spinning: bool = DEFAULT_ALLOW_SPINNING
) -> ort.SessionOptions:
    """Options for one-frame-at-a-time inference: all graph optimisations, sequential execution.

    ``allow_spinning``: onnxruntime's worker threads busy-wait between operators (onnxruntime's own default;
    off here, see ``DEFAULT_ALLOW_SPINNING``). On a quiet
    box that gives the lowest latency; on a box whose cores are shared with other work, turning it off
    gives the reader and tracker threads the CPU back (measured here on a loaded 2-core VM: mean per-frame
    overhead 1.9-2.1 ms instead of 3.1 ms, but a slower median ``session.run``).
    """
    if intra_op_threads < 1 or inter_op_threads < 1:
        raise DetectorError(
            f"thread counts must be >= 1, got intra {intra_op_threads}, inter {inter_op_threads}"
        )
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.intra_op_num_threads = intra_op_threads
    opts.inter_op_num_threads = inter_op_threads
    opts.log_severity_level = ORT_LOG_SEVERITY_ERROR
    if not allow_spinning:
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        opts.add_session_config_entry("session.inter_op.allow_spinning", "0")
    return opts


def load_session(
    model_path: Path,
    intra_op_threads: int = 2,
    inter_op_threads: int = 1,
    allow_spinning: bool = DEFAULT_ALLOW_SPINNING,
) -> ort.InferenceSession:
    """Verify ``model_path`` against the models table (a derived model, e.g. the int8 OSNet: against the
    sidecar written when it was built), then open it on the CPU.

    Raises ``DetectorError`` naming the file, the folder and the expected sha256 when the file is missing or
    altered (see ``campus_shared.assets.verify_model_file``), or when onnxruntime cannot load it.
    """
    try:
        verify_model_file(model_path)
    except AssetError as exc:
        raise DetectorError(str(exc)) from exc
    opts = session_options(intra_op_threads, inter_op_threads, allow_spinning)
    try:
        return ort.InferenceSession(str(model_path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own untyped errors
        raise DetectorError(f"onnxruntime cannot load {model_path}: {exc}") from exc
