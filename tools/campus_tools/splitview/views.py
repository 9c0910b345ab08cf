"""The split view's virtual cameras: their columns of the frame, their config (one handoff line near the
inner edge, the two lines associated) and the services' stages each runs on its crop."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field, replace
from pathlib import Path

from campus_detector.adapters.detector import Detector
from campus_detector.core.config import DetectorConfig
from campus_detector.core.embed_budget import EmbedBudget, EmbedBudgetConfig
from campus_detector.core.filters import PERSON_CLASS_ID
from campus_shared.config import CameraConfig, Line, LineRef, element_id
from campus_tracker.core import ByteTracker, IdAllocator
from campus_tracker.core.appearance import AppearanceBank, AppearanceConfig
from campus_tracker.core.config import TrackerConfig
from campus_tracker.core.handoff import DEFAULT_ENTRY_RETRIES, GlobalIds, HandoffPlanner, drift_config
from campus_tracker.core.scene.engine import SceneEngine

from campus_tools.pipeline import DEFAULT_CAMERA, camera_tracker_config

#: Handoff line position: this fraction of the view's width in from its inner edge.
LINE_INSET_NORM = 0.2
#: Detector input height is the frame's; the width is the crop's rounded up to this multiple.
INPUT_MULTIPLE = 32
#: The tracker's appearance veto and weight a default camera runs (shown in the command line's help).
SPLIT_APPEARANCE_VETO = camera_tracker_config(DEFAULT_CAMERA).appearance_veto_thresh
SPLIT_APPEARANCE_WEIGHT = camera_tracker_config(DEFAULT_CAMERA).appearance_weight


@dataclass(frozen=True, slots=True)
class Cols:
    """A view's columns ``[start, end)`` in full-frame pixels."""

    start: int
    end: int

    @property
    def width(self) -> int:
        """Columns in the view."""
        return self.end - self.start


def parse_cols(text: str) -> Cols:
    """``"A:B"`` -> ``Cols(A, B)``."""
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected START:END columns, got {text!r}") from exc
    if a < 0 or b <= a:
        raise argparse.ArgumentTypeError(f"columns must satisfy 0 <= START < END, got {text!r}")
    return Cols(a, b)


def camera_config(camera_id: str, other_id: str, cols: Cols, height: int, inner_right: bool) -> CameraConfig:
    """The virtual camera's config: one vertical handoff line ``LINE_INSET_NORM`` in from its inner edge;
    every other setting (detector, embedding budget, tracker, reid) is a default ``CameraConfig``'s, the
    shipped defaults a deployed camera runs."""
    x = 1.0 - LINE_INSET_NORM if inner_right else LINE_INSET_NORM
    # The line runs top to bottom; walking toward +x crosses it right_to_left (see LineDirectionNames).
    line = Line(
        name="edge",
        start=(x, 0.0),
        end=(x, 1.0),
        handoff=True,
        exit_direction="right_to_left" if inner_right else "left_to_right",
        associations=(LineRef(camera_id=other_id, line_id=element_id("edge")),),
    )
    return CameraConfig(
        camera_id=camera_id,
        name=camera_id,
        frame_size_px=(cols.width, height),
        lines=(line,),
    )


@dataclass(slots=True)
class ViewCamera:
    """One virtual camera's stages and results."""

    config: CameraConfig
    cols: Cols
    detector: Detector
    tracker: ByteTracker
    scene: SceneEngine
    budget: EmbedBudget
    appearance: AppearanceBank
    planner: HandoffPlanner
    ids: GlobalIds
    frames: list[int] = field(default_factory=list)
    track_ids: list[int] = field(default_factory=list)
    boxes: list[tuple[float, float, float, float]] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    final_global: dict[int, str] = field(default_factory=dict)
    #: Tracks that left through the handoff line and have not come back in.
    exited: set[int] = field(default_factory=set)
    #: Tracks the tracker has not ended (a lost one inside its buffer too): each holds its identity.
    live: set[int] = field(default_factory=set)
    #: Track -> its visits ``[first frame, global id it was given in it or None]``: a new visit starts when a
    #: track that left through the handoff line comes back in through it (see ``rows.camera_rows``).
    visits: dict[int, list[tuple[int, str | None]]] = field(default_factory=dict)
    crops: int = 0
    embed_s: float = 0.0
    #: Global id -> the last frame it was shown on a track, over both cameras (the run gives both cameras
    #: the same dict).
    shown: dict[str, int] = field(default_factory=dict)
    #: Whether tracks that end past the handoff line without crossing it are handed off as exits.
    end_exits: bool = True
    #: Frame time (seconds) -> frame number, to place an identity split at its first drifted sample.
    frame_at: dict[float, int] = field(default_factory=dict)


def budget_config(camera: CameraConfig) -> EmbedBudgetConfig:
    """The embedding budget a camera with this config runs (as the detector service builds it)."""
    d = camera.detector
    return EmbedBudgetConfig(every_s=d.embed_every_s, max_per_frame=d.max_embeddings_per_frame)


def _round_up(v: int, m: int) -> int:
    return ((v + m - 1) // m) * m


def _tracker_config(
    camera: CameraConfig,
    appearance_weight: float | None,
    min_box_frac: float | None,
    appearance_veto: float | None = None,
) -> TrackerConfig:
    """The view camera's tracker settings (a default camera's: the services' defaults) with the appearance
    weight, veto and ``min_box_frac`` given (``None``: the camera config's)."""
    cfg = camera_tracker_config(camera)
    if appearance_weight is not None:
        cfg = replace(cfg, appearance_weight=appearance_weight)
    if appearance_veto is not None:
        cfg = replace(cfg, appearance_veto_thresh=appearance_veto)
    return cfg if min_box_frac is None else replace(cfg, min_box_frac=min_box_frac)


def build_camera(
    camera_id: str,
    other_id: str,
    cols: Cols,
    height: int,
    inner_right: bool,
    fps: float,
    models: Path,
    appearance_weight: float | None = None,
    entry_retries: int = DEFAULT_ENTRY_RETRIES,
    min_box_frac: float | None = None,
    appearance_veto: float | None = None,
    split_on_drift: bool = True,
) -> ViewCamera:
    """Stages of one virtual camera (``appearance_weight``, ``appearance_veto`` and ``min_box_frac``
    override the camera config's tracker settings when given)."""
    cfg = camera_config(camera_id, other_id, cols, height, inner_right)
    det_cfg = DetectorConfig(
        model_kind="yolox",
        input_hw=(_round_up(height, INPUT_MULTIPLE), _round_up(cols.width, INPUT_MULTIPLE)),
        score_threshold=cfg.detector.conf_thres,
        nms_iou=cfg.detector.iou_thres,
        class_ids=(PERSON_CLASS_ID,),
    )
    detector = Detector(models / cfg.detector.model, det_cfg, intra_op_threads=2)
    lines = [(ln.start, ln.end) for ln in cfg.lines if ln.handoff]
    return ViewCamera(
        config=cfg,
        cols=cols,
        detector=detector,
        tracker=ByteTracker(
            _tracker_config(cfg, appearance_weight, min_box_frac, appearance_veto), fps, ids=IdAllocator()
        ),
        scene=SceneEngine(cfg, (cols.width, height), fps),
        budget=EmbedBudget(budget_config(cfg), lines),
        appearance=AppearanceBank(AppearanceConfig(samples_k=cfg.reid.samples_k)),
        planner=HandoffPlanner(
            {ln.name: ln.associations for ln in cfg.lines if ln.handoff and ln.associations},
            cfg.reid.samples_k,
            cfg.reid.entry_timeout_s,
            entry_retries=entry_retries,
            drift=drift_config(cfg) if split_on_drift else None,  # None too when the config turns it off
        ),
        ids=GlobalIds(camera_id, epoch=0),
    )
