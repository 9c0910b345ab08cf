"""One virtual camera's frame: detect, embed (within the budget), track, apply the scene rules, plan the
handoffs."""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt
from campus_detector.adapters.embedder import Embedder
from campus_detector.core.filters import PERSON_CLASS_ID
from campus_tracker.core import TrackerStep
from campus_tracker.core.handoff import HandoffCrossing, HandoffRequest, exit_sides
from campus_tracker.core.scene.types import SceneTrack

from campus_tools.splitview.cache import FrameCache
from campus_tools.splitview.views import ViewCamera


def step_camera(
    cam: ViewCamera,
    frame_index: int,
    t_s: float,
    image: npt.NDArray[np.uint8],
    embedder: Embedder,
    cache: FrameCache,
) -> tuple[HandoffRequest, ...]:
    """Detect, embed, track and apply the scene rules to one crop; returns the handoffs due."""
    crop = np.ascontiguousarray(image[:, cam.cols.start : cam.cols.end])
    boxes, det_scores = _detections(cam, frame_index, crop, cache)
    h, w = crop.shape[:2]
    scale = np.array([w, h, w, h], dtype=np.float64)
    chosen = cam.budget.select(t_s, boxes / scale)  # media time, as the detector service's budget
    emb = _embeddings(cam, frame_index, crop, boxes, chosen, embedder, cache)
    use_emb = cam.tracker.config.uses_embeddings
    step = cam.tracker.update(boxes, det_scores, embeddings=emb if use_emb else None, frame_wh=(w, h))
    has_emb = np.isin(step.det_indices, chosen)
    cam.appearance.update(t_s, [int(i) for i in step.track_ids[has_emb]], emb[step.det_indices[has_emb]])
    crossings = _handoff_crossings(cam, frame_index, t_s, step, h)
    cam.frame_at[t_s] = frame_index
    feet = {
        int(t): ((float(b[0]) + float(b[2])) / 2.0 / w, float(b[3]) / h)
        for t, b in zip(step.track_ids, step.boxes_xyxy, strict=True)
    }
    sides = exit_sides(cam.config, feet) if cam.end_exits else None
    requests = cam.planner.step(t_s, crossings, cam.appearance, cam.ids, step.ended_ids, sides)
    for tid, at in cam.planner.splits:
        _split_visit(cam, tid, cam.frame_at.get(at, frame_index))
    _record(cam, frame_index, step)
    cam.appearance.drop(list(step.ended_ids))
    return requests


def _detections(
    cam: ViewCamera, frame_index: int, crop: npt.NDArray[np.uint8], cache: FrameCache
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]:
    """The crop's person boxes ``(N, 4)`` (crop pixels) and scores ``(N,)``, from the cache if it has them."""
    cam_id = cam.config.camera_id
    cached = cache.dets.get((cam_id, frame_index))
    if cached is None:
        dets = cam.detector.detect(crop)
        cached = (dets.boxes_xyxy.astype(np.float64), dets.scores.astype(np.float32))
        cache.dets[(cam_id, frame_index)] = cached
    return cached


def _embeddings(
    cam: ViewCamera,
    frame_index: int,
    crop: npt.NDArray[np.uint8],
    boxes: npt.NDArray[np.float64],
    chosen: npt.NDArray[np.intp],
    embedder: Embedder,
    cache: FrameCache,
) -> npt.NDArray[np.float32]:
    """``(N, D)`` embeddings: the ``chosen`` rows' (computed or from the cache), zeros for the others."""
    cam_id = cam.config.camera_id
    emb = np.zeros((boxes.shape[0], embedder.info.dim), dtype=np.float32)
    missing = [int(r) for r in chosen if (cam_id, frame_index, int(r)) not in cache.emb]
    if missing:
        t0 = time.perf_counter()
        vecs = embedder.embed(crop, boxes[missing])
        cam.embed_s += time.perf_counter() - t0
        cam.crops += len(missing)
        for r, v in zip(missing, vecs, strict=True):
            cache.emb[(cam_id, frame_index, r)] = v
    for r in chosen:
        emb[int(r)] = cache.emb[(cam_id, frame_index, int(r))]
    return emb


def _handoff_crossings(
    cam: ViewCamera, frame_index: int, t_s: float, step: TrackerStep, height_px: int
) -> list[HandoffCrossing]:
    """The scene rules on the tracker's step; the handoff-line crossings, with each track's visits updated (a
    track that left through the line and comes back in starts a new visit)."""
    tracks = [
        SceneTrack(int(tid), PERSON_CLASS_ID, tuple(float(v) for v in box))  # type: ignore[arg-type]
        for tid, box in zip(step.track_ids, step.boxes_xyxy, strict=True)
    ]
    scene = cam.scene.step(frame_index, t_s, tracks, step.ended_ids)
    row_of = {int(t): k for k, t in enumerate(step.track_ids)}
    crossings = [
        HandoffCrossing(
            int(ev.track_id),
            ev.line,
            bool(ev.is_exit),
            ev.t_s,
            float(step.boxes_xyxy[row_of[ev.track_id], 3]) / height_px,
        )
        for ev in scene.events
        if ev.type == "line_crossed" and ev.handoff and ev.track_id in row_of and ev.line is not None
    ]
    for cr in crossings:
        if cr.is_exit:
            cam.exited.add(cr.track_id)
        elif cr.track_id in cam.exited:
            cam.exited.discard(cr.track_id)
            cam.visits.setdefault(cr.track_id, [(0, None)]).append((frame_index, None))
    return crossings


def _split_visit(cam: ViewCamera, track_id: int, frame_index: int) -> None:
    """The track's identity was split (its box shows another person from ``frame_index`` on): a new visit
    with the track's fresh own id starts there."""
    visits = cam.visits.setdefault(track_id, [(0, None)])
    start = max(frame_index, visits[-1][0] + 1)
    visits.append((start, cam.ids.own(track_id)))
    cam.exited.discard(track_id)


def _record(cam: ViewCamera, frame_index: int, step: TrackerStep) -> None:
    """Keep the step's rows (boxes in full-frame pixels) and the final identity of the tracks that ended."""
    for tid, box, score in zip(step.track_ids, step.boxes_xyxy, step.scores, strict=True):
        cam.shown[cam.ids.of(int(tid))] = frame_index
        cam.frames.append(frame_index)
        cam.track_ids.append(int(tid))
        x1, y1, x2, y2 = (float(v) for v in box)
        cam.boxes.append((x1 + cam.cols.start, y1, x2 + cam.cols.start, y2))
        cam.scores.append(float(score))
    cam.live.update(int(t) for t in step.track_ids)
    for tid in step.ended_ids:
        cam.final_global[tid] = cam.ids.of(tid)
        cam.live.discard(int(tid))
