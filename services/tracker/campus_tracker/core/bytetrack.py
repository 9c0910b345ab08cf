"""ByteTrack (two-stage association by detection score) with a vectorised Kalman filter.

Pure: no clock, no I/O; frames are counted by calls to :meth:`ByteTracker.update`. Boxes are ``x1,y1,x2,y2``
in the camera's image pixels (x right, y down). All tracks live in structure-of-arrays form, so prediction,
warping, cost matrices and Kalman updates are a handful of numpy calls per frame, not a loop over tracks.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from campus_shared.geometry import iou_xyxy

from campus_tracker.core import kalman
from campus_tracker.core.config import LOST_EXPAND_MAX, TrackerConfig
from campus_tracker.core.errors import TrackerInputError
from campus_tracker.core.ids import IdAllocator
from campus_tracker.core.matching import assign

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
IndexArray = npt.NDArray[np.intp]

#: Track status codes (internal).
_NEW = 0.0  # tentative: seen once, no id yet
_TRACKED = 1.0  # confirmed and matched in the current frame
_LOST = 2.0  # confirmed, unmatched for at most the track buffer

# The track table: one float64 row per track, so that keeping, dropping and adding tracks is one operation.
_MEAN = slice(0, 8)  # Kalman mean cx, cy, w, h, vcx, vcy, vw, vh (pixels, pixels/frame)
_PP = slice(8, 12)  # Kalman position variances (per coordinate)
_PV = slice(12, 16)  # position/velocity covariances
_VV = slice(16, 20)  # velocity variances
_COV = slice(8, 20)
_ID = 20  # track id, -1 while tentative (ids are small integers: exact in float64)
_STATUS = 21  # _NEW / _TRACKED / _LOST
_START = 22  # frame of the first detection
_LAST = 23  # last frame matched
_HITS = 24  # frames matched
_OBS = slice(25, 29)  # the last matched detection cx, cy, w, h (OC-SORT's last observation)
_FROZEN = slice(29, 49)  # the Kalman mean and covariance (columns 0-19) right after the last correction
_FMEAN = slice(29, 37)  # ... its mean
_FCOV = slice(37, 49)  # ... its covariance
_NCOL = 25  # the table without the observation columns (kept only when OCR or ORU is on)
_NCOL_OBSERVED = 49

#: Embedding rows with a norm below this count as "no embedding".
_EMB_MIN_NORM = 1e-6
#: Cost of a pair the appearance veto forbids (above every gate, which are at most 1).
_VETO_COST = 2.0


def split_by_score(
    scores: FloatArray, high_thresh: float, low_thresh: float
) -> tuple[IndexArray, IndexArray]:
    """ByteTrack's split of the detections by score -> indices (ascending) of the high ones
    (``score >= high_thresh``) and of the low ones (``low_thresh <= score < high_thresh``); the rest are
    dropped."""
    high = scores >= high_thresh
    return high.nonzero()[0], ((scores >= low_thresh) ^ high).nonzero()[0]


def _column_medians(values: FloatArray) -> FloatArray:
    """``np.median(values, axis=0)`` for a few rows, without its per-call overhead (same numbers)."""
    ordered: FloatArray = np.sort(values, axis=0)
    mid = ordered.shape[0] // 2
    middle: FloatArray = ordered[mid] if ordered.shape[0] % 2 else (ordered[mid - 1] + ordered[mid]) / 2.0
    return middle


def _without(idx: IndexArray, took: IndexArray, n: int) -> IndexArray:
    """The indices ``idx`` (ascending, below ``n``) less ``took``, ascending."""
    free = np.zeros(n, dtype=bool)
    free[idx] = True
    free[took] = False
    return free.nonzero()[0]


def _mark_lost(tab: FloatArray, rows: IndexArray) -> None:
    """Tracked tracks left unmatched become lost (in the working table)."""
    if rows.size:
        tab[rows, _STATUS] = _LOST
        # A lost box keeps moving but stops resizing. ByteTrack zeroes these before every prediction
        # of a lost track; prediction never changes a velocity, so zeroing once here is the same.
        tab[rows, 6:8] = 0.0


@dataclass(frozen=True, slots=True)
class _Report:
    """The tracks a frame reports, before the shape filter: (K,) matched detection rows, (K,) scores,
    (K,4) ``x1,y1,x2,y2`` boxes and the (K,5) table columns id, status, start, last, hits."""

    det: IndexArray
    scores: FloatArray
    xyxy: FloatArray
    ints: FloatArray

    def plus(self, det: IndexArray, scores: FloatArray, xyxy: FloatArray, ints: FloatArray) -> _Report:
        return _Report(
            np.concatenate([self.det, det]),
            np.concatenate([self.scores, scores]),
            np.concatenate([self.xyxy, xyxy]),
            np.concatenate([self.ints, ints]),
        )


@dataclass(frozen=True, slots=True)
class TrackOutput:
    """One reported track in one frame (see :meth:`TrackerStep.tracks`)."""

    track_id: int
    #: ``x1, y1, x2, y2`` in image pixels.
    box_xyxy: tuple[float, float, float, float]
    #: Score of the detection matched this frame.
    score: float
    #: Row of the matched detection in this frame's input arrays.
    det_index: int
    #: Frames in which the track was matched, this one included.
    hits: int
    #: Frames since the track's first detection (0 on that frame).
    age_frames: int


@dataclass(frozen=True, slots=True, eq=False)
class TrackerStep:
    """What one :meth:`ByteTracker.update` call produced (arrays are read-only, K = reported tracks).

    Only confirmed tracks matched in this frame are reported (tentative and lost tracks are not); every id
    appears at most once.
    """

    #: 1-based number of the frame (the count of ``update`` calls so far).
    frame_index: int
    #: (K,) track ids.
    track_ids: IntArray
    #: (K,4) ``x1,y1,x2,y2`` pixels: the matched detection or the Kalman state (``TrackerConfig.output_box``).
    boxes_xyxy: FloatArray
    #: (K,) scores of the matched detections.
    scores: FloatArray
    #: (K,) row of the matched detection in the input (``-1`` is reserved for unmatched tracks).
    det_indices: IntArray
    #: (K,) frames matched so far.
    hits: IntArray
    #: (K,) frames since each track's first detection.
    ages: IntArray
    #: Ids confirmed in this frame (the first frame each is reported).
    started_ids: tuple[int, ...]
    #: Ids removed in this frame (lost longer than the buffer, or duplicates); they never come back.
    ended_ids: tuple[int, ...]

    def __len__(self) -> int:
        return int(self.track_ids.shape[0])

    def tracks(self) -> tuple[TrackOutput, ...]:
        """The reported tracks as small objects (convenient, slower than the arrays)."""
        return tuple(
            TrackOutput(
                track_id=int(self.track_ids[k]),
                box_xyxy=(
                    float(self.boxes_xyxy[k, 0]),
                    float(self.boxes_xyxy[k, 1]),
                    float(self.boxes_xyxy[k, 2]),
                    float(self.boxes_xyxy[k, 3]),
                ),
                score=float(self.scores[k]),
                det_index=int(self.det_indices[k]),
                hits=int(self.hits[k]),
                age_frames=int(self.ages[k]),
            )
            for k in range(len(self))
        )


class ByteTracker:
    """Multi-object tracker for one camera.

    Args:
        config: thresholds and noise settings.
        frame_rate_hz: the stream's frame rate, converts ``config.track_buffer_s`` into frames.
        ids: the camera's id allocator (a fresh one by default); ids are never reused.
    """

    def __init__(self, config: TrackerConfig, frame_rate_hz: float, ids: IdAllocator | None = None) -> None:
        self.config = config
        self.frame_rate_hz = float(frame_rate_hz)
        self.max_frames_lost = config.max_frames_lost(frame_rate_hz)
        self._ids = ids if ids is not None else IdAllocator()
        std_position, std_velocity = config.kalman_std_weights(self.frame_rate_hz)
        self._kf = kalman.KalmanParams(std_position, std_velocity, config.nsa_kalman)
        self._frame = 0
        self._min_area = 0.0  # min_box_frac times the frame area of the current frame
        #: Whether the table keeps each track's last observation and its state (OCR, ORU need them).
        self._observed = config.observation_recovery or config.observation_reupdate
        self._tab: FloatArray = np.zeros((0, _NCOL_OBSERVED if self._observed else _NCOL))
        self._emb: FloatArray | None = None

    @property
    def frame_index(self) -> int:
        """Frames processed so far."""
        return self._frame

    @property
    def num_tracks(self) -> int:
        """Tracks held (tentative, tracked and lost)."""
        return int(self._tab.shape[0])

    def _check_inputs(
        self,
        boxes_xyxy: npt.ArrayLike,
        scores: npt.ArrayLike,
        warp: npt.ArrayLike | None,
        embeddings: npt.ArrayLike | None,
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        boxes = np.asarray(boxes_xyxy, dtype=np.float64)
        if boxes.size == 0:
            boxes = boxes.reshape(0, 4)
        sc = np.asarray(scores, dtype=np.float64)
        if sc.ndim != 1:
            sc = sc.reshape(-1)
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise TrackerInputError(f"boxes_xyxy: expected shape (N, 4), got {boxes.shape}")
        if sc.shape[0] != boxes.shape[0]:
            raise TrackerInputError(f"scores: expected shape ({boxes.shape[0]},), got {sc.shape}")
        if not math.isfinite(float(boxes.sum()) + float(sc.sum())):  # one NaN would poison a Kalman state
            raise TrackerInputError("boxes_xyxy/scores: NaN or infinite values")
        w = None
        if warp is not None:
            w = np.asarray(warp, dtype=np.float64)
            if w.shape != (2, 3):
                raise TrackerInputError(f"warp: expected a (2, 3) affine, got shape {w.shape}")
        e = None
        if embeddings is not None:
            e = np.asarray(embeddings, dtype=np.float64)
            if e.ndim != 2 or e.shape[0] != boxes.shape[0]:
                raise TrackerInputError(f"embeddings: expected shape ({boxes.shape[0]}, D), got {e.shape}")
            if self._emb is not None and self._emb.shape[1] != e.shape[1]:
                raise TrackerInputError(
                    f"embeddings: dimension {e.shape[1]} differs from earlier frames' {self._emb.shape[1]}"
                )
        return boxes, sc, w, e

    def _embedding_distance(
        self, track_rows: npt.NDArray[np.intp], det_rows: npt.NDArray[np.intp], det_emb: FloatArray
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """``(T, D)`` cosine distance / 2 in [0, 1] between the tracks' EMAs and the detections' embeddings,
        and where both sides have one."""
        assert self._emb is not None
        t_emb = self._emb[track_rows]
        d_emb = det_emb[det_rows]
        t_norm = np.linalg.norm(t_emb, axis=1, keepdims=True)
        d_norm = np.linalg.norm(d_emb, axis=1, keepdims=True)
        t_n = t_emb / np.maximum(t_norm, _EMB_MIN_NORM)
        d_n = d_emb / np.maximum(d_norm, _EMB_MIN_NORM)
        dist = np.clip(1.0 - t_n @ d_n.T, 0.0, 2.0) / 2.0
        return dist, (t_norm > _EMB_MIN_NORM) & (d_norm > _EMB_MIN_NORM).T

    def _appearance_cost(
        self,
        cost: FloatArray,
        track_rows: npt.NDArray[np.intp],
        det_rows: npt.NDArray[np.intp],
        det_emb: FloatArray,
        blend: bool = True,
    ) -> FloatArray:
        """Blend the cosine distance into the motion cost (BoT-SORT-style gating; with ``blend``), then
        apply the veto.

        Where both have an embedding, the distance is below ``appearance_thresh`` and the motion cost below
        ``proximity_thresh``, the cost becomes ``min(cost, (1 - w) cost + w d)`` with ``d`` the cosine
        distance / 2 in [0, 1] and ``w = appearance_weight``; elsewhere the motion cost is kept. Where both
        have an embedding and ``d`` exceeds ``appearance_veto_thresh``, the pair cannot match at all.
        """
        cfg = self.config
        emb_cost, both = self._embedding_distance(track_rows, det_rows, det_emb)
        out = cost
        if blend and cfg.appearance_weight > 0.0:
            usable = both & (emb_cost <= cfg.appearance_thresh) & (cost <= cfg.proximity_thresh)
            blended = (1.0 - cfg.appearance_weight) * cost + cfg.appearance_weight * emb_cost
            out = np.where(usable, np.minimum(blended, cost), cost)
        if cfg.appearance_veto_thresh < 1.0:
            out = np.where(both & (emb_cost > cfg.appearance_veto_thresh), _VETO_COST, out)
        return out

    def update(
        self,
        boxes_xyxy: npt.ArrayLike,
        scores: npt.ArrayLike,
        *,
        warp: npt.ArrayLike | None = None,
        embeddings: npt.ArrayLike | None = None,
        frame_wh: tuple[int, int] | None = None,
    ) -> TrackerStep:
        """Advance one frame.

        Args:
            boxes_xyxy: (N,4) detections ``x1,y1,x2,y2`` in this frame's pixels.
            scores: (N,) detector confidences in [0, 1].
            warp: optional (2,3) affine mapping the previous frame's pixels to this frame's (camera motion);
                applied to every Kalman state after prediction, before association.
            embeddings: optional (N,D) appearance embeddings (any scale; cosine is used; zero rows: none).
                Only used when ``config.uses_embeddings`` (an appearance weight or veto is set); tracks keep
                an EMA of their matched detections' ones.
            frame_wh: the frame's width and height in pixels, for ``config.min_box_frac`` (without it no
                reported box is dropped for its size).

        Returns:
            The confirmed tracks matched in this frame, with the ids started and ended in it.
        """
        boxes, scores_a, warp_a, emb = self._check_inputs(boxes_xyxy, scores, warp, embeddings)
        self._frame += 1
        frame = self._frame
        self._min_area = 0.0 if frame_wh is None else self.config.min_box_frac * frame_wh[0] * frame_wh[1]
        status = self._tab[:, _STATUS]  # every track's status before this frame
        tab, iou_all = self._predict(boxes, warp_a)
        if self.config.motion_compensation and tab.shape[0] and boxes.shape[0]:
            iou_all = self._compensate_motion(tab, status, boxes, scores_a, iou_all)
        if self.config.lost_expand_per_s > 0.0 and boxes.shape[0]:
            self._buffer_lost(tab, status, boxes, iou_all, frame)
        matched_det, left_hi = self._associate(tab, status, iou_all, boxes, scores_a, emb)

        matched = matched_det >= 0
        m_idx = matched.nonzero()[0]
        out_det = matched_det[m_idx]
        out_scores = scores_a[out_det]
        sub, started = self._correct(tab, m_idx, boxes[out_det], out_scores, frame)
        _mark_lost(tab, (~matched & (status == _TRACKED)).nonzero()[0])

        keep, ended = self._removals(tab, matched | (status != _NEW), frame)
        duplicates, dup_ended = self._duplicates(tab, keep, m_idx, out_det, iou_all)
        ended += dup_ended
        if duplicates is not None:
            keep[duplicates] = False
            shown = keep[m_idx]
            sub, out_det, out_scores = sub[shown], out_det[shown], out_scores[shown]
        report = _Report(
            det=out_det,
            scores=out_scores,
            xyxy=boxes[out_det] if self.config.output_box == "detection" else kalman.cxcywh_to_xyxy(sub),
            ints=sub[:, _ID : _HITS + 1],
        )

        births = self._births(left_hi, scores_a)
        if births.size:
            btab = self._birth_rows(boxes[births], frame)
            if frame == 1:  # ByteTrack confirms the first frame's tracks at once
                btab[:, _STATUS] = _TRACKED
                started += self._confirm(btab, range(births.shape[0]))
                report = report.plus(births, scores_a[births], boxes[births], btab[:, _ID : _HITS + 1])
            self._tab = np.concatenate([tab[keep], btab])
        else:
            self._tab = tab[keep]

        if emb is not None or self._emb is not None:
            self._update_embeddings(emb, matched_det, keep, births)
        return self._step(frame, report, started, ended)

    # -- the stages of one frame, in ``update``'s order --------------------------------------------------
    def _predict(self, boxes: FloatArray, warp: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        """Kalman prediction of every track (on a copy of the table: the tracker's state is replaced, never
        edited in place), then the camera-motion warp -> the working table and the (T, N) IoU of the
        predicted boxes with the detections."""
        tab = self._tab.copy()
        mean = tab[:, _MEAN]
        cov = tab[:, _COV].reshape(-1, 3, 4)  # a view into the table
        kalman.predict_into(mean, cov, self._kf)
        if warp is not None and tab.shape[0]:
            w_mean, w_cov = kalman.warp(mean, cov, warp)
            mean[...] = w_mean
            cov[...] = w_cov
        if warp is not None and tab.shape[0] and self._observed:
            # the last observation and the state saved with it move with the image too (OCR, ORU)
            f_mean, f_cov = kalman.warp(tab[:, _FMEAN], tab[:, _FCOV].reshape(-1, 3, 4), warp)
            tab[:, _FMEAN] = f_mean
            tab[:, _FCOV] = f_cov.reshape(-1, 12)
            obs = np.concatenate([tab[:, _OBS], np.zeros((tab.shape[0], 4))], axis=1)
            tab[:, _OBS] = kalman.warp(obs, np.zeros((tab.shape[0], 3, 4)), warp)[0][:, :4]
        return tab, iou_xyxy(kalman.cxcywh_to_xyxy(mean), boxes, area_a=tab[:, 2] * tab[:, 3])

    def _compensate_motion(
        self, tab: FloatArray, status: FloatArray, boxes: FloatArray, scores: FloatArray, iou_all: FloatArray
    ) -> FloatArray:
        """Camera motion from the detections alone (``motion_compensation``): the tracks tracked last frame
        matched to the high-score detections on IoU; when enough pairs matched, their median centre residual
        shifts every prediction in ``tab`` (in place), and each track's last observation with it -> the IoU
        matrix of the shifted predictions."""
        cfg = self.config
        rows = (status == _TRACKED).nonzero()[0]
        hi = (scores >= cfg.track_high_thresh).nonzero()[0]
        if rows.size < cfg.motion_min_pairs or hi.size < cfg.motion_min_pairs:
            return iou_all
        probe = assign(1.0 - iou_all[rows][:, hi], cfg.match_thresh)
        if probe.rows.size < cfg.motion_min_pairs:
            return iou_all
        residual = kalman.xyxy_to_cxcywh(boxes[hi[probe.cols]])[:, :2] - tab[rows[probe.rows], 0:2]
        shift = _column_medians(residual)
        tab[:, 0:2] += shift
        if self._observed:  # the last observation (OCR) and the state saved with it (ORU) move too
            tab[:, 25:27] += shift
            tab[:, 29:31] += shift
        return iou_xyxy(kalman.cxcywh_to_xyxy(tab[:, _MEAN]), boxes, area_a=tab[:, 2] * tab[:, 3])

    def _buffer_lost(
        self, tab: FloatArray, status: FloatArray, boxes: FloatArray, iou_all: FloatArray, frame: int
    ) -> None:
        """Buffered IoU (``lost_expand_per_s``): the rows of ``iou_all`` of the lost tracks are replaced (in
        place) by the IoU of their predicted box and each detection, both widened on every side by the
        fraction ``lost_expand_per_s`` x seconds lost (at most ``LOST_EXPAND_MAX``) of their own size."""
        rows = (status == _LOST).nonzero()[0]
        if not rows.size:
            return
        lost_s = (frame - tab[rows, _LAST]) / self.frame_rate_hz
        grow = np.minimum(self.config.lost_expand_per_s * lost_s, LOST_EXPAND_MAX)[:, None]  # (L, 1)
        mean = tab[rows, 0:4]
        half_w = mean[:, 2:3] * (0.5 + grow)
        half_h = mean[:, 3:4] * (0.5 + grow)
        t_x1, t_x2 = mean[:, 0:1] - half_w, mean[:, 0:1] + half_w
        t_y1, t_y2 = mean[:, 1:2] - half_h, mean[:, 1:2] + half_h
        dw = (boxes[:, 2] - boxes[:, 0])[None, :] * grow  # (L, N): each detection widened by the row's factor
        dh = (boxes[:, 3] - boxes[:, 1])[None, :] * grow
        d_x1, d_x2 = boxes[None, :, 0] - dw, boxes[None, :, 2] + dw
        d_y1, d_y2 = boxes[None, :, 1] - dh, boxes[None, :, 3] + dh
        iw = np.maximum(np.minimum(t_x2, d_x2) - np.maximum(t_x1, d_x1), 0.0)
        ih = np.maximum(np.minimum(t_y2, d_y2) - np.maximum(t_y1, d_y1), 0.0)
        inter = iw * ih
        union = (t_x2 - t_x1) * (t_y2 - t_y1) + (d_x2 - d_x1) * (d_y2 - d_y1) - inter
        iou_all[rows] = inter / np.maximum(union, 1e-9)

    def _associate(
        self,
        tab: FloatArray,
        status: FloatArray,
        iou_all: FloatArray,
        boxes: FloatArray,
        scores: FloatArray,
        emb: FloatArray | None,
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """The association stages (high, low, optionally OCR, tentative) -> each track's matched detection
        (``-1``: none) and the high-score detections nobody took (ascending)."""
        cfg = self.config
        n_trk, n_det = status.shape[0], scores.shape[0]
        hi_idx, lo_idx = split_by_score(scores, cfg.track_high_thresh, cfg.track_low_thresh)
        matched_det = np.full(n_trk, -1, dtype=np.intp)
        is_new = status == _NEW
        pool = (~is_new).nonzero()[0]
        # The appearance veto also guards the low-score and tentative stages (the blend is stage 1's only).
        veto = emb is not None and self._emb is not None and cfg.appearance_veto_thresh < 1.0
        veto_emb = emb if veto else None

        left_hi = hi_idx
        if pool.size and hi_idx.size:
            rows, took = self._match_high(pool, hi_idx, iou_all, scores, emb)
            if rows.size:
                matched_det[rows] = took
                left_hi = _without(hi_idx, took, n_det)
        if lo_idx.size and pool.size:
            second = (status == _TRACKED) | (status == _LOST) if cfg.low_match_lost else status == _TRACKED
            rem = ((matched_det < 0) & second).nonzero()[0]
            if rem.size:
                rows, took = self._match_low(rem, lo_idx, iou_all, veto_emb)
                matched_det[rows] = took
        if cfg.observation_recovery and left_hi.size and pool.size:
            rem = ((matched_det < 0) & ~is_new).nonzero()[0]
            if rem.size:
                rows, took = self._match_observed(tab, rem, left_hi, boxes, veto_emb)
                if rows.size:
                    matched_det[rows] = took
                    left_hi = _without(left_hi, took, n_det)
        if left_hi.size and pool.size != n_trk:
            rows, took = self._match_tentative(is_new.nonzero()[0], left_hi, iou_all, scores, veto_emb)
            if rows.size:
                matched_det[rows] = took
                left_hi = _without(left_hi, took, n_det)
        return matched_det, left_hi

    def _match_high(
        self,
        pool: IndexArray,
        hi_idx: IndexArray,
        iou_all: FloatArray,
        scores: FloatArray,
        emb: FloatArray | None,
    ) -> tuple[IndexArray, IndexArray]:
        """Stage 1: confirmed (tracked + lost) tracks against high-score detections, on the (score-fused)
        IoU blended with appearance -> matched (track rows, detection indices)."""
        cfg = self.config
        iou1 = iou_all if pool.size == iou_all.shape[0] else iou_all[pool]
        if hi_idx.size != iou_all.shape[1]:
            iou1 = iou1[:, hi_idx]
        cost1 = 1.0 - (iou1 * scores[hi_idx] if cfg.fuse_score else iou1)
        if emb is not None and cfg.uses_embeddings and self._emb is not None:
            cost1 = self._appearance_cost(cost1, pool, hi_idx, emb)
        a1 = assign(cost1, cfg.match_thresh)
        return pool[a1.rows], hi_idx[a1.cols]

    def _match_low(
        self, rem: IndexArray, lo_idx: IndexArray, iou_all: FloatArray, veto_emb: FloatArray | None
    ) -> tuple[IndexArray, IndexArray]:
        """Stage 2: tracks tracked last frame and still unmatched against low-score detections, on plain IoU
        (and the appearance veto) -> matched (track rows, detection indices)."""
        cost2 = 1.0 - iou_all[rem][:, lo_idx]
        if veto_emb is not None:
            cost2 = self._appearance_cost(cost2, rem, lo_idx, veto_emb, blend=False)
        a2 = assign(cost2, self.config.low_match_thresh)
        return rem[a2.rows], lo_idx[a2.cols]

    def _match_observed(
        self,
        tab: FloatArray,
        rem: IndexArray,
        left_hi: IndexArray,
        boxes: FloatArray,
        veto_emb: FloatArray | None,
    ) -> tuple[IndexArray, IndexArray]:
        """OCR (``observation_recovery``): confirmed tracks still unmatched against the high-score detections
        left over, on plain IoU with each track's last observed box (and the appearance veto) -> matched
        (track rows, detection indices)."""
        cost = 1.0 - iou_xyxy(kalman.cxcywh_to_xyxy(tab[rem, _OBS]), boxes[left_hi])
        if veto_emb is not None:
            cost = self._appearance_cost(cost, rem, left_hi, veto_emb, blend=False)
        a = assign(cost, self.config.ocr_match_thresh)
        return rem[a.rows], left_hi[a.cols]

    def _match_tentative(
        self,
        tentative: IndexArray,
        left_hi: IndexArray,
        iou_all: FloatArray,
        scores: FloatArray,
        veto_emb: FloatArray | None,
    ) -> tuple[IndexArray, IndexArray]:
        """Stage 3: tentative tracks against the high-score detections left over, on the (score-fused) IoU
        (and the appearance veto) -> matched (track rows, detection indices)."""
        cfg = self.config
        iou3 = iou_all[tentative][:, left_hi]
        cost3 = 1.0 - (iou3 * scores[left_hi] if cfg.fuse_score else iou3)
        if veto_emb is not None:
            cost3 = self._appearance_cost(cost3, tentative, left_hi, veto_emb, blend=False)
        a3 = assign(cost3, cfg.unconfirmed_match_thresh)
        return tentative[a3.rows], left_hi[a3.cols]

    def _correct(
        self, tab: FloatArray, m_idx: IndexArray, det_xyxy: FloatArray, det_scores: FloatArray, frame: int
    ) -> tuple[FloatArray, list[int]]:
        """Kalman correction of every matched track (rows ``m_idx`` of the working table, updated in place)
        at once, with their bookkeeping; a tentative track matched again is confirmed and gets its id ->
        the matched rows and the ids started."""
        sub = tab[m_idx]
        started: list[int] = []
        if m_idx.size:
            z = kalman.xyxy_to_cxcywh(det_xyxy)
            if self.config.observation_reupdate:
                self._reupdate(sub, z, det_scores, frame)
            kalman.update_into(sub[:, _MEAN], sub[:, _COV].reshape(-1, 3, 4), z, det_scores, self._kf)
            if self._observed:
                sub[:, _OBS] = z
                sub[:, _FROZEN] = sub[:, 0:20]
            started = self._confirm(sub, (sub[:, _STATUS] == _NEW).nonzero()[0].tolist())
            sub[:, _STATUS] = _TRACKED
            sub[:, _LAST] = frame
            sub[:, _HITS] += 1.0
            tab[m_idx] = sub
        return sub, started

    def _reupdate(self, sub: FloatArray, z: FloatArray, scores: FloatArray, frame: int) -> None:
        """ORU (``observation_reupdate``): the rows of ``sub`` (matched tracks, in place) that were lost for
        ``k > 1`` frames restart from the Kalman state saved at their last observation and run ``k - 1``
        predict + update steps on virtual observations on the straight line from that observation to ``z``,
        then one predict to this frame; the caller's update with ``z`` itself follows."""
        gap = frame - sub[:, _LAST]
        rows = ((sub[:, _STATUS] == _LOST) & (gap > 1.0)).nonzero()[0]
        if not rows.size:
            return
        mean = sub[rows, _FMEAN]
        cov = sub[rows, _FCOV].reshape(-1, 3, 4)
        start, step_z, gaps, sc = sub[rows, _OBS], z[rows] - sub[rows, _OBS], gap[rows], scores[rows]
        for step in range(1, int(gaps.max())):
            act = (gaps > step).nonzero()[0]  # the tracks whose gap still has a virtual frame at this step
            m, c = mean[act], cov[act]
            kalman.predict_into(m, c, self._kf)
            virtual = start[act] + step_z[act] * (step / gaps[act])[:, None]
            kalman.update_into(m, c, virtual, sc[act], self._kf)
            mean[act], cov[act] = m, c
        kalman.predict_into(mean, cov, self._kf)
        sub[rows, _MEAN] = mean
        sub[rows, _COV] = cov.reshape(-1, 12)

    def _confirm(self, rows: FloatArray, which: Iterable[int]) -> list[int]:
        """New ids for the rows ``which`` of (part of) a track table, in place, in that order -> the ids."""
        started: list[int] = []
        for k in which:
            new_id = self._ids.next_id()
            rows[k, _ID] = new_id
            started.append(new_id)
        return started

    def _removals(
        self, tab: FloatArray, keep: npt.NDArray[np.bool_], frame: int
    ) -> tuple[npt.NDArray[np.bool_], list[int]]:
        """Ageing: ``keep`` (matched or confirmed tracks: unmatched tentative ones go) less the lost tracks
        past the buffer (matched and tentative tracks were seen in this or the previous frame, so only lost
        ones can be that old) -> the rows kept and the ids ended."""
        ended: list[int] = []
        if tab.shape[0] and frame - tab[:, _LAST].min() > self.max_frames_lost:
            expired = (frame - tab[:, _LAST]) > self.max_frames_lost
            ended.extend(int(i) for i in tab[expired, _ID])
            keep &= ~expired
        return keep, ended

    def _duplicates(
        self,
        tab: FloatArray,
        keep: npt.NDArray[np.bool_],
        m_idx: IndexArray,
        out_det: IndexArray,
        iou_all: FloatArray,
    ) -> tuple[IndexArray | None, list[int]]:
        """Duplicates (off by default): a lost track whose prediction overlaps the detection a tracked track
        took this frame (IoU above ``duplicate_iou_thresh``) is the same person twice; the younger goes
        (ByteTrack compares the two tracks' boxes; the matched detection is nearly the same box) -> the rows
        to drop (None: none) and their ids."""
        if self.config.duplicate_iou_thresh >= 1.0 or not m_idx.size:
            return None, []
        lost_rows = (keep & (tab[:, _STATUS] == _LOST)).nonzero()[0]
        dup_l, dup_t = (iou_all[lost_rows][:, out_det] > self.config.duplicate_iou_thresh).nonzero()
        if not dup_t.size:
            return None, []
        rows_t = m_idx[dup_t]
        rows_l = lost_rows[dup_l]
        drop = np.unique(np.where(tab[rows_t, _START] < tab[rows_l, _START], rows_l, rows_t))
        return drop, [int(i) for i in tab[drop, _ID]]

    def _births(self, left_hi: IndexArray, scores: FloatArray) -> IndexArray:
        """The high-score detections nobody took that are sure enough to start a track."""
        return left_hi[scores[left_hi] >= self.config.new_track_thresh] if left_hi.size else left_hi

    def _birth_rows(self, boxes: FloatArray, frame: int) -> FloatArray:
        """Table rows of new tentative tracks at (B, 4) ``x1,y1,x2,y2`` boxes."""
        n_new = boxes.shape[0]
        b_mean, b_cov = kalman.initiate(kalman.xyxy_to_cxcywh(boxes), self._kf)
        btab = np.zeros((n_new, self._tab.shape[1]))
        btab[:, _MEAN] = b_mean
        btab[:, _COV] = b_cov.reshape(n_new, 12)
        if self._observed:
            btab[:, _OBS] = b_mean[:, :4]
            btab[:, _FROZEN] = btab[:, 0:20]
        btab[:, _ID] = -1.0
        btab[:, _STATUS] = _NEW
        btab[:, _START] = frame
        btab[:, _LAST] = frame
        btab[:, _HITS] = 1.0
        return btab

    def _step(self, frame: int, report: _Report, started: list[int], ended: list[int]) -> TrackerStep:
        """The frame's result: the reported tracks whose box passes the shape filter, as read-only arrays."""
        cfg = self.config
        out_det, out_scores, out_xyxy, out_ints = report.det, report.scores, report.xyxy, report.ints
        w = out_xyxy[:, 2] - out_xyxy[:, 0]
        h = out_xyxy[:, 3] - out_xyxy[:, 1]
        shape_ok = (w * h > self._min_area) & (w <= cfg.aspect_ratio_thresh * h)
        if not shape_ok.all():
            out_det, out_xyxy, out_ints = out_det[shape_ok], out_xyxy[shape_ok], out_ints[shape_ok]
            out_scores = out_scores[shape_ok]
        ints = out_ints.astype(np.int64)
        ints[:, _STATUS - _ID] = out_det  # the status column is reused for the detection index
        ints[:, _START - _ID] = frame - ints[:, _START - _ID]  # start frame -> age in frames
        ints.setflags(write=False)
        out_xyxy.setflags(write=False)
        out_scores.setflags(write=False)
        return TrackerStep(
            frame_index=frame,
            track_ids=ints[:, 0],
            boxes_xyxy=out_xyxy,
            scores=out_scores,
            det_indices=ints[:, _STATUS - _ID],
            hits=ints[:, _HITS - _ID],
            ages=ints[:, _START - _ID],
            started_ids=tuple(started),
            ended_ids=tuple(ended),
        )

    def _update_embeddings(
        self,
        emb: FloatArray | None,
        matched_det: npt.NDArray[np.intp],
        keep: npt.NDArray[np.bool_],
        births: npt.NDArray[np.intp],
    ) -> None:
        """Keep the per-track embedding table in step with the track table (EMA over matched frames)."""
        cfg = self.config
        n_trk = matched_det.shape[0]
        dim = emb.shape[1] if emb is not None else (self._emb.shape[1] if self._emb is not None else 0)
        state = np.zeros((n_trk, dim)) if self._emb is None else self._emb.copy()
        if emb is not None:
            m_idx = (matched_det >= 0).nonzero()[0]
            if m_idx.size:
                old = state[m_idx]
                fresh = emb[matched_det[m_idx]]
                fresh = fresh / np.maximum(np.linalg.norm(fresh, axis=1, keepdims=True), _EMB_MIN_NORM)
                has_old = np.linalg.norm(old, axis=1, keepdims=True) > _EMB_MIN_NORM
                mixed = np.where(has_old, cfg.ema_alpha * old + (1.0 - cfg.ema_alpha) * fresh, fresh)
                state[m_idx] = mixed / np.maximum(np.linalg.norm(mixed, axis=1, keepdims=True), _EMB_MIN_NORM)
        b_emb = np.zeros((births.shape[0], dim))
        if emb is not None and births.size:
            raw = emb[births]
            b_emb = raw / np.maximum(np.linalg.norm(raw, axis=1, keepdims=True), _EMB_MIN_NORM)
        self._emb = np.concatenate([state[keep], b_emb])
