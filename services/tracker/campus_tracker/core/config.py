"""Tracker tunables: one frozen dataclass, the twin of the tracker part of the shared ``CameraConfig``."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from campus_tracker.core.errors import TrackerConfigError

#: The frame rate at which ``std_weight_position`` / ``std_weight_velocity`` hold as given.
KALMAN_REFERENCE_FPS = 30.0

#: The most ``lost_expand_per_s`` widens a box by: this fraction of its width and height on each side.
LOST_EXPAND_MAX = 0.5

#: Which box a confirmed track reports for a frame in which it was matched.
OutputBox = Literal["detection", "kalman"]


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Settings of :class:`campus_tracker.core.ByteTracker` (ByteTrack with optional BoT-SORT extras).

    Scores are detector confidences in [0, 1]; costs are ``1 - IoU`` (optionally fused with the score), so a
    *higher* match threshold accepts *weaker* overlaps. The defaults are the one set every service and tool
    runs; they were chosen by a held-out protocol over a fixed candidate grid, jointly on MOT17 train (FRCNN
    public detections, 14-30 fps, leave one sequence out) and PETS09-S2L1 (YOLOX-Nano at 7 fps, one half of
    the clip chosen on, the other scored): docs/BENCHMARKS.md, section 25. The seed's
    ``aspect_ratio_thresh`` was 5; the value here follows ByteTrack/BoT-SORT (1.6).
    """

    #: Detections scoring at least this take part in the first (high-score) association and may start
    #: tracks. Lower keeps more true people; higher keeps fewer false positives out of the first stage.
    track_high_thresh: float = 0.6
    #: Detections scoring in ``[track_low_thresh, track_high_thresh)`` are used only in the second stage to
    #: keep existing tracks alive through partial occlusion; below it they are dropped.
    track_low_thresh: float = 0.05
    #: An unmatched high detection starts a (tentative) track only if it scores at least this.
    new_track_thresh: float = 0.75
    #: First-stage gate on the cost ``1 - IoU*score``: pairs costlier than this never match.
    match_thresh: float = 0.9
    #: Second-stage gate on ``1 - IoU`` for low-score detections (stricter: these are less reliable).
    low_match_thresh: float = 0.6
    #: Gate on the cost for tentative tracks (one frame old) against the leftover high detections.
    unconfirmed_match_thresh: float = 0.7
    #: A lost track is kept (and can be recovered with its id) for this long, in seconds of video.
    track_buffer_s: float = 2.0
    #: Output boxes with width/height above this are not reported (a standing person is taller than wide).
    aspect_ratio_thresh: float = 1.6
    #: Output boxes smaller than this fraction of the frame's area are not reported (0.001 of a 768x576
    #: frame is 442 px^2, about 13x34 px; relative, so one value serves any resolution). Off (0) by default:
    #: MOT17 annotates people far smaller than PETS09 does, so no one value served both. Needs the frame
    #: size (``update(frame_wh=...)``); without it no box is dropped for its size.
    min_box_frac: float = 0.0
    #: Multiply IoU by the detection score in the first and tentative stages (ByteTrack's ``fuse_score``).
    fuse_score: bool = True
    #: Scale the Kalman measurement noise by ``(1 - score)`` (StrongSORT's NSA Kalman): confident boxes pull
    #: the state harder.
    nsa_kalman: bool = False
    #: Kalman process noise: position standard deviation per frame as a fraction of box width/height.
    std_weight_position: float = 1.0 / 20.0
    #: Kalman process noise: velocity standard deviation per frame as a fraction of box width/height.
    std_weight_velocity: float = 1.0 / 80.0
    #: The two ``std_weight_*`` are per frame at ``KALMAN_REFERENCE_FPS`` (30); at another frame rate both
    #: are multiplied by ``(30 / fps) ** kalman_fps_scaling``: 0 keeps them per frame whatever the rate, 1
    #: scales them with the time between frames (a walker's box moves and turns more between two frames at
    #: 7 fps than at 30), so one setting serves cameras from 7 to 30 fps.
    kalman_fps_scaling: float = 1.0
    #: Which box a matched track reports: the matched detection or the Kalman-updated state.
    output_box: OutputBox = "kalman"
    #: A lost track overlapping a tracked track's matched detection with IoU above this is a duplicate and the
    #: younger of the two is removed (ByteTrack uses 0.85); 1.0, the default, turns the check off (on MOT17
    #: train it changed nothing measurable).
    duplicate_iou_thresh: float = 1.0
    #: Appearance hook (BoT-SORT style), off at 0.0: weight of the cosine distance in the first-stage cost,
    #: ``cost = (1 - w) * iou_cost + w * appearance_cost``; used only when ``update()`` gets embeddings.
    appearance_weight: float = 0.0
    #: Appearance: pairs with a cosine distance above this get no appearance benefit (cost left at IoU's).
    appearance_thresh: float = 0.25
    #: Appearance: pairs whose IoU cost exceeds this get no appearance benefit (too far apart to trust it).
    proximity_thresh: float = 0.5
    #: Appearance: exponential moving average factor of a track's embedding (weight of the old embedding).
    ema_alpha: float = 0.9
    #: Appearance veto: a track and a detection that both have an embedding and whose cosine distance / 2
    #: (``(1 - cos) / 2`` in [0, 1]) exceeds this never match, in any stage, however well they overlap. IoU
    #: alone hands a track to whoever steps into its box: two people crossing, or one leaving the view while
    #: another enters at the same spot. 0.2 (cosine 0.6) keeps about 99.5 % of a track's own samples on the
    #: PETS09 split view (OSNet x0_25) and stops two of its three crossing swaps; 1.0 turns it off. Acts only
    #: when ``update()`` gets embeddings (not on MOT17's public detections or the pipeline, which give none).
    appearance_veto_thresh: float = 0.2
    #: Camera motion from the detections alone (no image needed): each frame, the tracks tracked in the
    #: previous frame are matched to the high-score detections on IoU, and the median of the matched pairs'
    #: centre residuals (detection minus prediction) shifts every track's prediction before association,
    #: recovering the common image motion a constant-velocity Kalman filter lags behind. On a fixed camera
    #: the shift is the median of a few noisy residuals: on PETS09 it cost 0.5 MOTA and 1.1 IDF1, on MOT17
    #: it gained 0.5 HOTA (+1 to +4 on the moving cameras); the held-out protocol keeps it on. A fixed camera
    #: may turn it off.
    motion_compensation: bool = True
    #: Motion compensation acts only when at least this many pairs matched (fewer: no shift that frame).
    motion_min_pairs: float = 3.0
    #: Buffered IoU for lost tracks (C-BIoU, Yang et al. 2023), off at 0: when a lost track is associated,
    #: its predicted box and each detection are both widened by this fraction of their width and height
    #: per second the track has been lost (at most ``LOST_EXPAND_MAX``), so a person who re-appears beside
    #: where a constant-velocity prediction put them still overlaps. In seconds, so one value serves any
    #: frame rate.
    lost_expand_per_s: float = 0.0
    #: Let the second (low-score) stage also recover lost tracks, not only the tracks tracked last frame
    #: (ByteTrack's rule): a person coming out of an occlusion often scores low for a frame or two.
    low_match_lost: bool = False
    #: OC-SORT's observation-centric recovery (OCR, Cao et al. 2023), off by default: after the high- and
    #: low-score stages, the confirmed tracks still unmatched are matched to the high-score detections left
    #: over on the IoU of their last *observed* box instead of their Kalman prediction (plain IoU, gated at
    #: ``ocr_match_thresh``). A person who stopped or slowed behind an occluder, while the prediction walked
    #: on, is still found where they were last seen. Before the tentative stage, so a confirmed track has
    #: the first claim on what is left.
    observation_recovery: bool = False
    #: OCR's gate on ``1 - IoU`` with the last observed box (OC-SORT's IoU 0.3 is 0.7).
    ocr_match_thresh: float = 0.7
    #: OC-SORT's observation-centric re-update (ORU), off by default: when a lost track is matched again
    #: after a gap of ``k`` frames, its Kalman filter is re-run from its state at its last observation along
    #: a virtual straight trajectory from that observation to the new one (one predict and one update per
    #: frame of the gap), so afterwards its velocity is the one the person moved at, not the one the
    #: prediction drifted on. Per frame of the gap, so it holds at any frame rate.
    observation_reupdate: bool = False

    def __post_init__(self) -> None:
        for name in (
            "track_high_thresh",
            "track_low_thresh",
            "new_track_thresh",
            "ema_alpha",
            "appearance_veto_thresh",
            "min_box_frac",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise TrackerConfigError(f"{name}: must be in [0, 1], got {value!r}")
        if self.track_low_thresh > self.track_high_thresh:
            raise TrackerConfigError(
                f"track_low_thresh: must not exceed track_high_thresh ({self.track_high_thresh!r}), "
                f"got {self.track_low_thresh!r}"
            )
        for name in (
            "match_thresh",
            "low_match_thresh",
            "unconfirmed_match_thresh",
            "duplicate_iou_thresh",
            "ocr_match_thresh",
        ):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise TrackerConfigError(f"{name}: must be in (0, 1], got {value!r}")
        for name in ("track_buffer_s", "std_weight_position", "std_weight_velocity", "lost_expand_per_s"):
            if getattr(self, name) < 0.0:
                raise TrackerConfigError(f"{name}: must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.kalman_fps_scaling <= 2.0:
            raise TrackerConfigError(
                f"kalman_fps_scaling: must be in [0, 2], got {self.kalman_fps_scaling!r}"
            )
        if self.motion_min_pairs < 1.0:
            raise TrackerConfigError(f"motion_min_pairs: must be >= 1, got {self.motion_min_pairs!r}")
        if self.aspect_ratio_thresh <= 0.0:
            raise TrackerConfigError(f"aspect_ratio_thresh: must be > 0, got {self.aspect_ratio_thresh!r}")
        if not 0.0 <= self.appearance_weight <= 1.0:
            raise TrackerConfigError(f"appearance_weight: must be in [0, 1], got {self.appearance_weight!r}")
        if self.output_box not in ("detection", "kalman"):
            raise TrackerConfigError(f"output_box: must be 'detection' or 'kalman', got {self.output_box!r}")

    @property
    def uses_embeddings(self) -> bool:
        """Whether :meth:`ByteTracker.update` uses embeddings (an appearance weight or a veto is set)."""
        return self.appearance_weight > 0.0 or self.appearance_veto_thresh < 1.0

    def kalman_std_weights(self, frame_rate_hz: float) -> tuple[float, float]:
        """``(std_weight_position, std_weight_velocity)`` at ``frame_rate_hz`` (``kalman_fps_scaling``)."""
        if frame_rate_hz <= 0.0:
            raise TrackerConfigError(f"frame_rate_hz: must be > 0, got {frame_rate_hz!r}")
        scale = (KALMAN_REFERENCE_FPS / frame_rate_hz) ** self.kalman_fps_scaling
        return self.std_weight_position * scale, self.std_weight_velocity * scale

    def max_frames_lost(self, frame_rate_hz: float) -> int:
        """The track buffer in frames at ``frame_rate_hz`` (rounded, at least 1)."""
        if frame_rate_hz <= 0.0:
            raise TrackerConfigError(f"frame_rate_hz: must be > 0, got {frame_rate_hz!r}")
        return max(1, round(self.track_buffer_s * frame_rate_hz))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The names of every field, in declaration order (the shared ``CameraConfig`` twin uses them)."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> TrackerConfig:
        """Build a config from a mapping (e.g. parsed JSON); unknown fields are rejected by name."""
        known = set(cls.field_names())
        unknown = sorted(set(values) - known)
        if unknown:
            raise TrackerConfigError(
                f"unknown tracker config field(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        expected_types: dict[str, tuple[type, ...]] = {}
        for f in dataclasses.fields(cls):
            default = f.default
            if isinstance(default, bool):
                expected_types[f.name] = (bool,)
            elif isinstance(default, float):
                expected_types[f.name] = (int, float)
            else:
                expected_types[f.name] = (str,)
        for name, value in values.items():
            ok = isinstance(value, expected_types[name])
            if ok and expected_types[name] == (int, float) and isinstance(value, bool):
                ok = False
            if not ok:
                raise TrackerConfigError(f"{name}: wrong type {type(value).__name__} for value {value!r}")
        converted: dict[str, Any] = {
            k: float(v) if expected_types[k] == (int, float) else v for k, v in values.items()
        }
        return cls(**converted)
