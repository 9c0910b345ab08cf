"""The detector's result type."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

F32 = npt.NDArray[np.float32]
I64 = npt.NDArray[np.int64]
Bool = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True, eq=False)
class Detections:
    """Detections of one frame.

    Attributes:
        boxes_xyxy: ``(N, 4)`` float32 x1, y1, x2, y2 in pixels of the frame given to the detector.
        scores: ``(N,)`` float32 confidence in [0, 1] (YOLOX: objectness x class probability).
        class_ids: ``(N,)`` int64 COCO class ids (person = 0).
    """

    boxes_xyxy: F32
    scores: F32
    class_ids: I64

    def __post_init__(self) -> None:
        n = self.boxes_xyxy.shape[0]
        if self.boxes_xyxy.shape != (n, 4) or self.scores.shape != (n,) or self.class_ids.shape != (n,):
            raise ValueError(
                "Detections needs boxes (N,4), scores (N,) and class_ids (N,), got "
                f"{self.boxes_xyxy.shape}, {self.scores.shape}, {self.class_ids.shape}"
            )

    def __len__(self) -> int:
        return int(self.scores.shape[0])

    @staticmethod
    def empty() -> Detections:
        """No detections."""
        return Detections(
            np.zeros((0, 4), dtype=np.float32), np.zeros(0, dtype=np.float32), np.zeros(0, dtype=np.int64)
        )

    def select(self, keep: Bool | npt.NDArray[np.intp]) -> Detections:
        """The detections picked by a boolean mask ``(N,)`` or an index array (new arrays)."""
        return Detections(self.boxes_xyxy[keep], self.scores[keep], self.class_ids[keep])

    def strongest(self, limit: int) -> Detections:
        """At most ``limit`` detections, the highest scores first (all of them, in order, when fewer)."""
        if len(self) <= limit:
            return self
        return self.select(np.argsort(-self.scores, kind="stable")[:limit])

    def of_class(self, class_id: int) -> Detections:
        """Only the detections of one class."""
        return self.select(self.class_ids == class_id)
