"""Which camera runs an embedder, on which boxes: the one place the detector service and the offline pipeline
(``campus_tools.pipeline``) both call, so a camera's config gives the same embeddings in both.

- :func:`embedder_wanted`: the embedding model a camera runs, or None (only with a ``handoff`` line);
- :func:`embed_budget_for`: the camera's :class:`~campus_detector.core.embed_budget.EmbedBudget`;
- :func:`media_time_s`: the time the budget runs on, ``frame index / fps`` (the source's nominal rate; both
  callers use it, so both pick the same boxes);
- :func:`open_embedder`: the camera's :class:`~campus_detector.adapters.embedder.Embedder`, or None (its
  ``embedding_precision``: fp32 from the models folder, int8 from the model cache, see
  :mod:`campus_detector.core.embedder_file`);
- :func:`embed_persons`: one frame's person boxes the budget picks, embedded (detection row -> vector).

Wiring, not core: :func:`embed_persons` runs the model (I/O-free but not pure: the budget keeps state).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import numpy.typing as npt
from campus_shared.assets import int8_file_for, sidecar_path
from campus_shared.config import PERSON_CLASS, CameraConfig
from campus_shared.paths import default_model_cache_dir

from campus_detector.adapters.embedder import Embedder
from campus_detector.core.detections import Detections
from campus_detector.core.embed_budget import EmbedBudget, EmbedBudgetConfig
from campus_detector.core.embedder_file import EmbedderFile, choose_embedder_file

log = logging.getLogger(__name__)

#: Detection row -> unit-length appearance embedding ``(D,)``.
RowEmbeddings = dict[int, npt.NDArray[np.float32]]


def embedder_wanted(config: CameraConfig) -> str | None:
    """The embedding model a camera with this config runs, or None: appearance embeddings are computed only
    when a line of the camera hands people to re-identification (``handoff``) and the budget allows any.
    Without a handoff line nothing needs them, so the camera runs what the offline pipeline runs (detector
    and tracker, no appearance) and saves the embedder's CPU."""
    d = config.detector
    if d.max_embeddings_per_frame == 0 or not any(line.handoff for line in config.lines):
        return None
    return d.embedding_model


def embed_budget_for(config: CameraConfig) -> EmbedBudget:
    """A fresh embedding budget for the camera: its periods and cap, near its handoff lines."""
    d = config.detector
    lines = [(ln.start, ln.end) for ln in config.lines if ln.handoff]
    cfg = EmbedBudgetConfig(every_s=d.embed_every_s, max_per_frame=d.max_embeddings_per_frame)
    return EmbedBudget(cfg, handoff_lines=lines)


def media_time_s(frame_index: int, fps: float) -> float:
    """A frame's media time, seconds: ``frame_index / fps`` (0-based index; a live source's index counts the
    frames it dropped, so this keeps pace with the camera). Raises ``ValueError`` for ``fps <= 0``."""
    if not fps > 0.0:
        raise ValueError(f"a frame rate must be > 0, got {fps}")
    return frame_index / fps


def embedder_key(config: CameraConfig) -> tuple[str, str] | None:
    """What decides the embedder a camera loads (model, precision), or None: a new one is opened when it
    changes."""
    model = embedder_wanted(config)
    return None if model is None else (model, config.detector.embedding_precision)


def embedder_file_for(config: CameraConfig, cache_dir: Path) -> EmbedderFile | None:
    """The file the camera's embedder loads (looking in ``cache_dir`` for an int8 one), or None."""
    model = embedder_wanted(config)
    if model is None:
        return None
    precision = config.detector.embedding_precision
    int8 = cache_dir / int8_file_for(model)
    present = precision == "int8" and int8.is_file() and sidecar_path(int8).is_file()
    return choose_embedder_file(model, precision, present, str(cache_dir.resolve()))


def open_embedder(
    config: CameraConfig, models_dir: Path, intra_op_threads: int = 1, cache_dir: Path | None = None
) -> Embedder | None:
    """The camera's embedder, or None when it runs none: fp32 from ``models_dir``, or with
    ``embedding_precision: int8`` the int8 twin from ``cache_dir`` (default: the model cache,
    ``campus_shared.paths.default_model_cache_dir``); a missing int8 file logs one warning and runs fp32.
    Raises ``DetectorError`` for a missing or altered file (checked against the table or the sidecar)."""
    cache = cache_dir or default_model_cache_dir()
    chosen = embedder_file_for(config, cache)
    if chosen is None:
        return None
    if chosen.fallback is not None:
        log.warning("%s", chosen.fallback)
    path = (cache if chosen.in_cache else models_dir) / chosen.file
    return Embedder(
        path,
        intra_op_threads=intra_op_threads,
        wire_model=config.detector.embedding_model,
        precision=chosen.precision,
    )


def embed_persons(
    embedder: Embedder | None,
    budget: EmbedBudget,
    t_s: float,
    image: npt.NDArray[np.uint8],
    dets: Detections,
) -> RowEmbeddings:
    """Embeddings of the person boxes of ``dets`` (pixels of ``image``) the budget picks at media time ``t_s``
    (:func:`media_time_s`; row of ``dets`` -> vector); empty without an embedder or a pick. Frames must come
    in order (a time going back starts the budget afresh)."""
    if embedder is None or len(dets) == 0:
        return {}
    rows = np.flatnonzero(dets.class_ids == PERSON_CLASS)
    h, w = image.shape[:2]
    boxes_norm = dets.boxes_xyxy[rows].astype(np.float64) / np.array([w, h, w, h])
    chosen = rows[budget.select(t_s, boxes_norm)]
    if chosen.shape[0] == 0:
        return {}
    vectors = embedder.embed(image, dets.boxes_xyxy[chosen])
    return {int(r): v for r, v in zip(chosen, vectors, strict=True)}
