"""The detector's settings (a frozen value; the service builds it from the camera config)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from campus_detector.core.errors import DetectorError
from campus_detector.core.filters import SEED_CLASS_IDS

ModelKind = Literal["yolox", "picodet"]

#: The default model file (in the models folder).
DEFAULT_MODEL_FILE = "yolox_nano_dynamic_hw.onnx"
#: Default YOLOX input (height, width): the seed's 640 width at a 16:9-friendly height.
DEFAULT_INPUT_HW: tuple[int, int] = (384, 640)
#: Default score threshold (objectness x class). Lower finds more people and more false boxes; the tracker's
#: two-stage association uses the low-score boxes to keep tracks alive.
DEFAULT_SCORE_THRESHOLD = 0.2  # a default camera's (campus_shared.config.DetectorSettings.conf_thres)
#: NMS IoU from the model cards: YOLOX 0.45, PicoDet 0.6.
NMS_IOU_BY_KIND: dict[ModelKind, float] = {"yolox": 0.45, "picodet": 0.6}

PolygonNorm = tuple[tuple[float, float], ...]


def model_kind_for(file_name: str) -> ModelKind:
    """``picodet`` for a PicoDet file name, else ``yolox``."""
    return "picodet" if "picodet" in file_name.lower() else "yolox"


@dataclass(frozen=True, slots=True)
class DetectorConfig:
    """How frames are turned into detections.

    Attributes:
        model_kind: which decoder the model file needs.
        input_hw: model input height and width in pixels (YOLOX: multiples of 32; PicoDet: 416x416).
            Bigger finds smaller people at a quadratic cost in time.
        score_threshold: minimum score kept (before NMS, so it also bounds the NMS work).
        nms_iou: class-aware NMS IoU; ``None`` takes the model card's value.
        class_ids: COCO classes kept (default the seed's person, backpack, handbag, suitcase).
        remove_areas_norm: polygons in normalised [0, 1] frame coordinates; a detection whose foot point
            (box bottom centre) falls inside one is dropped.
    """

    model_kind: ModelKind = "yolox"
    input_hw: tuple[int, int] = DEFAULT_INPUT_HW
    score_threshold: float = DEFAULT_SCORE_THRESHOLD
    nms_iou: float | None = None
    class_ids: tuple[int, ...] = SEED_CLASS_IDS
    remove_areas_norm: tuple[PolygonNorm, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.score_threshold <= 1.0:
            raise DetectorError(f"score_threshold must be in [0, 1], got {self.score_threshold}")
        if self.nms_iou is not None and not 0.0 < self.nms_iou <= 1.0:
            raise DetectorError(f"nms_iou must be in (0, 1], got {self.nms_iou}")
        h, w = self.input_hw
        if self.model_kind == "yolox" and (h <= 0 or w <= 0 or h % 32 or w % 32):
            raise DetectorError(f"YOLOX input size must be positive multiples of 32, got {h}x{w}")
        if not self.class_ids:
            raise DetectorError("class_ids must name at least one class")

    @property
    def effective_nms_iou(self) -> float:
        """The NMS IoU in use."""
        return NMS_IOU_BY_KIND[self.model_kind] if self.nms_iou is None else self.nms_iou
