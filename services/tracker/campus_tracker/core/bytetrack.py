"""ByteTrack (two-stage association by detection score) with a vectorised Kalman filter.

Pure: no clock, no I/O; frames are counted by calls to :meth:`ByteTracker.update`. Boxes are ``x1,y1,x2,y2``
in the camera's image pixels (x right, y down). All tracks live in structure-of-arrays form, so prediction,
warping, cost matrices and Kalman updates are a handful of numpy calls per frame, not a loop over tracks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from campus_tracker.core import kalman
from campus_tracker.core.config import TrackerConfig
from campus_tracker.core.errors import TrackerInputError
from campus_tracker.core.ids import IdAllocator
from campus_tracker.core.matching import assign, iou_xyxy

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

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
_NCOL = 25

#: Embedding rows with a norm below this count as "no embedding".
_EMB_MIN_NORM = 1e-6
#: Cost of a pair the appearance veto forbids (above every gate, which are at most 1).
_VETO_COST = 2.0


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
        self._kf = kalman.KalmanParams(
            config.std_weight_position, config.std_weight_velocity, config.nsa_kalman
        )
        self._frame = 0
        self._tab: FloatArray = np.zeros((0, _NCOL))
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

        Returns:
            The confirmed tracks matched in this frame, with the ids started and ended in it.
        """
        cfg = self.config
        boxes, scores_a, warp_a, emb = self._check_inputs(boxes_xyxy, scores, warp, embeddings)
        self._frame += 1
        frame = self._frame
        n_det = boxes.shape[0]

        high = scores_a >= cfg.track_high_thresh
        hi_idx = high.nonzero()[0]
        lo_idx = ((scores_a >= cfg.track_low_thresh) ^ high).nonzero()[0]  # low <= score < high

        # Predict every track (a copy of the table: the tracker's state is replaced, never edited in place).
        tab = self._tab.copy()
        n_trk = tab.shape[0]
        status = self._tab[:, _STATUS]
        mean = tab[:, _MEAN]
        cov = tab[:, _COV].reshape(-1, 3, 4)  # a view into the table
        kalman.predict_into(mean, cov, self._kf)
        if warp_a is not None and n_trk:
            w_mean, w_cov = kalman.warp(mean, cov, warp_a)
            mean[...] = w_mean
            cov[...] = w_cov
        iou_all = iou_xyxy(kalman.cxcywh_to_xyxy(mean), boxes, area_a=tab[:, 2] * tab[:, 3])
        matched_det = np.empty(n_trk, dtype=np.intp)
        matched_det.fill(-1)
        fuse = cfg.fuse_score
        # The appearance veto also guards the low-score and tentative stages (the blend is stage 1's only).
        veto = emb is not None and self._emb is not None and cfg.appearance_veto_thresh < 1.0

        # Stage 1: confirmed (tracked + lost) tracks against high-score detections.
        is_new = status == _NEW
        pool = (~is_new).nonzero()[0]
        left_hi = hi_idx
        if pool.size and hi_idx.size:
            iou1 = iou_all if pool.size == n_trk else iou_all[pool]
            if hi_idx.size != n_det:
                iou1 = iou1[:, hi_idx]
            cost1 = 1.0 - (iou1 * scores_a[hi_idx] if fuse else iou1)
            if emb is not None and cfg.uses_embeddings and self._emb is not None:
                cost1 = self._appearance_cost(cost1, pool, hi_idx, emb)
            a1 = assign(cost1, cfg.match_thresh)
            if a1.rows.size:
                took = hi_idx[a1.cols]
                matched_det[pool[a1.rows]] = took
                free = high.copy()
                free[took] = False
                left_hi = free.nonzero()[0]

        # Stage 2: still-unmatched tracks that were tracked last frame against low-score detections.
        if lo_idx.size and pool.size:
            rem = ((matched_det < 0) & (status == _TRACKED)).nonzero()[0]
            if rem.size:
                cost2 = 1.0 - iou_all[rem][:, lo_idx]
                if veto:
                    cost2 = self._appearance_cost(cost2, rem, lo_idx, emb, blend=False)  # type: ignore[arg-type]
                a2 = assign(cost2, cfg.low_match_thresh)
                matched_det[rem[a2.rows]] = lo_idx[a2.cols]

        # Stage 3: tentative tracks against the high detections left over.
        if left_hi.size and pool.size != n_trk:
            tentative = is_new.nonzero()[0]
            iou3 = iou_all[tentative][:, left_hi]
            cost3 = 1.0 - (iou3 * scores_a[left_hi] if fuse else iou3)
            if veto:
                cost3 = self._appearance_cost(cost3, tentative, left_hi, emb, blend=False)  # type: ignore[arg-type]
            a3 = assign(cost3, cfg.unconfirmed_match_thresh)
            if a3.rows.size:
                took = left_hi[a3.cols]
                matched_det[tentative[a3.rows]] = took
                free = np.zeros(n_det, dtype=bool)
                free[left_hi] = True
                free[took] = False
                left_hi = free.nonzero()[0]

        # Kalman correction of every matched track at once; bookkeeping on the matched rows.
        matched = matched_det >= 0
        m_idx = matched.nonzero()[0]
        out_det = matched_det[m_idx]
        out_scores = scores_a[out_det]
        sub = tab[m_idx]
        started: list[int] = []
        if m_idx.size:
            kalman.update_into(
                sub[:, _MEAN],
                sub[:, _COV].reshape(-1, 3, 4),
                kalman.xyxy_to_cxcywh(boxes[out_det]),
                out_scores,
                self._kf,
            )
            for k in (sub[:, _STATUS] == _NEW).nonzero()[0].tolist():
                new_id = self._ids.next_id()
                sub[k, _ID] = new_id
                started.append(new_id)
            sub[:, _STATUS] = _TRACKED
            sub[:, _LAST] = frame
            sub[:, _HITS] += 1.0
            tab[m_idx] = sub
        lost_now = (~matched & (status == _TRACKED)).nonzero()[0]
        if lost_now.size:
            tab[lost_now, _STATUS] = _LOST
            # A lost box keeps moving but stops resizing. ByteTrack zeroes these before every prediction
            # of a lost track; prediction never changes a velocity, so zeroing once here is the same.
            tab[lost_now, 6:8] = 0.0

        # Removal: unmatched tentative tracks; lost tracks past the buffer (matched and tentative tracks
        # were seen in this or the previous frame, so only lost ones can be that old).
        keep = matched | ~is_new
        ended: list[int] = []
        if n_trk and frame - tab[:, _LAST].min() > self.max_frames_lost:
            expired = (frame - tab[:, _LAST]) > self.max_frames_lost
            ended.extend(int(i) for i in tab[expired, _ID])
            keep &= ~expired

        # Duplicates (off by default): a lost track whose prediction overlaps the detection a tracked track
        # took this frame (IoU above ``duplicate_iou_thresh``) is the same person twice; the younger goes
        # (ByteTrack compares the two tracks' boxes; the matched detection is nearly the same box).
        out_rows = None
        if cfg.duplicate_iou_thresh < 1.0 and m_idx.size:
            lost_rows = (keep & (tab[:, _STATUS] == _LOST)).nonzero()[0]
            dup_l, dup_t = (iou_all[lost_rows][:, out_det] > cfg.duplicate_iou_thresh).nonzero()
            if dup_t.size:
                rows_t = m_idx[dup_t]
                rows_l = lost_rows[dup_l]
                drop = np.unique(np.where(tab[rows_t, _START] < tab[rows_l, _START], rows_l, rows_t))
                ended.extend(int(i) for i in tab[drop, _ID])
                keep[drop] = False
                out_rows = keep[m_idx]

        # Report the confirmed tracks matched in this frame (every matched track is confirmed by now).
        if out_rows is not None:
            sub, out_det, out_scores = sub[out_rows], out_det[out_rows], out_scores[out_rows]
        if cfg.output_box == "detection":
            out_xyxy = boxes[out_det]
        else:
            out_xyxy = kalman.cxcywh_to_xyxy(sub)
        out_ints = sub[:, _ID : _HITS + 1]  # id, status, start, last, hits

        # New tentative tracks from the high detections nobody took (confirmed at once on the first frame).
        births = left_hi[scores_a[left_hi] >= cfg.new_track_thresh] if left_hi.size else left_hi
        n_new = births.shape[0]
        kept = tab[keep]
        if n_new:
            b_mean, b_cov = kalman.initiate(kalman.xyxy_to_cxcywh(boxes[births]), self._kf)
            btab = np.zeros((n_new, _NCOL))
            btab[:, _MEAN] = b_mean
            btab[:, _COV] = b_cov.reshape(n_new, 12)
            btab[:, _ID] = -1.0
            btab[:, _STATUS] = _NEW
            btab[:, _START] = frame
            btab[:, _LAST] = frame
            btab[:, _HITS] = 1.0
            if frame == 1:  # ByteTrack confirms the first frame's tracks at once
                btab[:, _STATUS] = _TRACKED
                for k in range(n_new):
                    new_id = self._ids.next_id()
                    btab[k, _ID] = new_id
                    started.append(new_id)
                out_det = np.concatenate([out_det, births])
                out_scores = np.concatenate([out_scores, scores_a[births]])
                out_xyxy = np.concatenate([out_xyxy, boxes[births]])
                out_ints = np.concatenate([out_ints, btab[:, _ID : _HITS + 1]])
            self._tab = np.concatenate([kept, btab])
        else:
            self._tab = kept

        if emb is not None or self._emb is not None:
            self._update_embeddings(emb, matched_det, keep, births)

        w = out_xyxy[:, 2] - out_xyxy[:, 0]
        h = out_xyxy[:, 3] - out_xyxy[:, 1]
        shape_ok = (w * h > cfg.min_box_area) & (w <= cfg.aspect_ratio_thresh * h)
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
