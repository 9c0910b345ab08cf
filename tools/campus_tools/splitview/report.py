"""The split view's scores (handoffs judged one by one, person pairs, one person in two places, the former
link check, IDF1 with and without re-identification) and its output files (rules: ``splitscore``)."""

from __future__ import annotations

import json
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from campus_tools.splitscore import (
    JudgedHandoff,
    Rows,
    frame_matches,
    frames_by_track,
    fresh_ids_for_copies,
    idf1,
    link_scores,
    majority_truth,
    pair_scores,
    repeated_frame_ids,
    score_handoffs,
    true_view_change_events,
    view_rows,
    visit_person,
)
from campus_tools.splitview.handoffs import Counters
from campus_tools.splitview.rows import camera_rows, camera_visit_ids, write_mot
from campus_tools.splitview.views import ViewCamera


@dataclass(frozen=True, slots=True)
class SplitReport:
    """What ``report.json`` holds (all fractions in 0..1; the rules are ``campus_tools.splitscore``'s).

    ``handoff_*``: handoffs judged one by one (precision over handoffs made, recall over true view
    changes); ``pair_*``: (west person, east person) pairs joined by one global id, and the people whose
    own pair is joined (``person_link_recall``); ``repeated_frame_ids``: (frame, global id) pairs that occur
    more than once; ``link_*``: the former per-global-id check (majority person of each part);
    ``global_idf1`` after the copies of repeated pairs got fresh ids; ``idf1_no_reid``: the same tracks
    with their own ids.
    """

    handoff_precision: float
    handoff_recall: float
    pair_precision: float
    person_link_recall: float
    repeated_frame_ids: int
    global_idf1: float
    idf1_no_reid: float
    handoffs_predicted: int
    handoffs_true: int
    handoffs_correct: int
    pairs: int
    pairs_right: int
    people_linked: int
    link_precision: float
    link_recall: float
    links: int
    links_right: int
    people_both_views: int
    exits: int
    entries: int
    frames: int
    wall_s: float
    embed_crops: int
    embed_ms_per_crop: float
    embed_ms_per_frame: float


def score(
    gt: Rows, west: ViewCamera, east: ViewCamera, counters: Counters, frames: int, wall_s: float
) -> tuple[SplitReport, Rows, Rows]:
    """Score a finished run; returns the report and the two views' global-id rows."""
    gt = Rows(gt.frames[gt.frames <= frames], gt.ids[gt.frames <= frames], gt.boxes[gt.frames <= frames])
    gw, ge = view_rows(gt, west.cols.start, west.cols.end), view_rows(gt, east.cols.start, east.cols.end)
    ints: dict[str, int] = {}
    hw, he = camera_rows(west, ints, True), camera_rows(east, ints, True)
    own: dict[str, int] = {}
    bw, be = camera_rows(west, own, False), camera_rows(east, own, False)
    offset = frames + 1
    g_all = Rows.concat([gw, ge.shifted(offset)])
    links = link_scores((gw, ge), (hw, he))
    pairs = pair_scores((gw, ge), (hw, he))
    both = Rows.concat([hw, he])
    holders = np.concatenate([bw.ids, be.ids])
    repeated = repeated_frame_ids(both.frames, both.ids)
    unique_ids = fresh_ids_for_copies(both.frames, both.ids, holders)
    hw_u = Rows(hw.frames, unique_ids[: len(hw)], hw.boxes)
    he_u = Rows(he.frames, unique_ids[len(hw) :], he.boxes)
    truth = {("west", k): v for k, v in majority_truth(gw, bw).items()}
    truth |= {("east", k): v for k, v in majority_truth(ge, be).items()}
    cams = {"west": west, "east": east}
    _record_tracks(cams, {"west": (gw, bw), "east": (ge, be)}, truth, own, counters)
    matched = {"west": frames_by_track(gw, bw), "east": frames_by_track(ge, be)}
    handoffs = score_handoffs(_judge_matches(cams, matched, own, counters), true_view_change_events((gw, ge)))
    crops = west.crops + east.crops
    embed_s = west.embed_s + east.embed_s
    report = SplitReport(
        handoff_precision=handoffs.precision,
        handoff_recall=handoffs.recall,
        pair_precision=pairs.precision,
        person_link_recall=pairs.recall,
        repeated_frame_ids=repeated,
        global_idf1=idf1(g_all, Rows.concat([hw_u, he_u.shifted(offset)])),
        idf1_no_reid=idf1(g_all, Rows.concat([bw, be.shifted(offset)])),
        handoffs_predicted=handoffs.made,
        handoffs_true=handoffs.true_changes,
        handoffs_correct=handoffs.right,
        pairs=pairs.pairs,
        pairs_right=pairs.right_pairs,
        people_linked=pairs.people_linked,
        link_precision=links.precision,
        link_recall=links.recall,
        links=links.links,
        links_right=links.right_links,
        people_both_views=links.people_both_views,
        exits=counters.exits,
        entries=counters.entries,
        frames=frames,
        wall_s=wall_s,
        embed_crops=crops,
        embed_ms_per_crop=1000.0 * embed_s / crops if crops else 0.0,
        embed_ms_per_frame=1000.0 * embed_s / frames if frames else 0.0,
    )
    return report, hw, he


def _record_tracks(
    cams: dict[str, ViewCamera],
    view_rows_gt_own: dict[str, tuple[Rows, Rows]],
    truth: dict[tuple[str, int], int],
    own: dict[str, int],
    counters: Counters,
) -> None:
    """Fill ``counters.track_truth`` and ``counters.tracks``: per track its true person, frames, global ids
    per visit and the frames matched to each true person (``view_rows_gt_own``: camera -> the view's gt rows
    and its rows with the tracks' own ids, numbered by ``own``)."""
    cover: dict[tuple[str, int], Counter[int]] = defaultdict(Counter)
    for cam_id, (g_view, b_view) in view_rows_gt_own.items():
        for _, true_id, pred_id in frame_matches(g_view, b_view):
            cover[(cam_id, pred_id)][true_id] += 1
    for cam_id, cam in cams.items():
        tids = np.asarray(cam.track_ids, dtype=np.int64)
        fr = np.asarray(cam.frames, dtype=np.int64)
        for tid in sorted(set(cam.track_ids)):
            person = truth.get((cam_id, own[cam.ids.born(tid)]))
            if person is not None:
                counters.track_truth[f"{cam_id}-{tid}"] = person
            mine = fr[tids == tid]
            counters.tracks[f"{cam_id}-{tid}"] = {
                "first": int(mine.min()),
                "last": int(mine.max()),
                "rows": int(mine.size),
                "global_id": cam.final_global.get(tid, cam.ids.of(tid)),
                "visits": [[start, gid] for start, gid in camera_visit_ids(cam, tid)],
                "persons": dict(cover[(cam_id, own[cam.ids.born(tid)])].most_common()),
            }


def _visit_bounds(cam: ViewCamera, track_id: int, frame: int) -> tuple[int, int | None]:
    """``[start, end)`` frames of the visit of ``cam``'s track that holds ``frame`` (end None: open)."""
    starts = [start for start, _ in cam.visits.get(track_id, [(0, None)])]
    k = max((i for i, st in enumerate(starts) if st <= frame), default=0)
    return starts[k], starts[k + 1] if k + 1 < len(starts) else None


def _judge_matches(
    cams: dict[str, ViewCamera],
    matched: dict[str, dict[int, list[tuple[int, int]]]],
    own: dict[str, int],
    counters: Counters,
) -> list[JudgedHandoff]:
    """Judge each match by the true person of the entering visit against the exiting visit's (up to its
    exit), filling ``counters.judged`` (``matched``: camera -> own id -> ``(frame, true id)`` matches)."""
    out: list[JudgedHandoff] = []
    for cam_id, tid, gid, sim, exit_id, frame, start in counters.matches:
        _, end = _visit_bounds(cams[cam_id], tid, frame)
        enter_rows = matched[cam_id].get(own[cams[cam_id].ids.born(tid)], [])
        entering = visit_person(enter_rows, start, end)
        exit_cam, exit_track, exit_frame = (
            exit_id.split("-")[0],
            int(exit_id.split("-")[1]),
            int(exit_id.split("-")[2]),
        )
        x_start, x_end = _visit_bounds(cams[exit_cam], exit_track, exit_frame)
        x_end = exit_frame + 1 if x_end is None else min(x_end, exit_frame + 1)
        exit_rows = matched[exit_cam].get(own[cams[exit_cam].ids.born(exit_track)], [])
        source = visit_person(exit_rows, x_start, x_end)
        judged = JudgedHandoff(entering, source, 0 if cam_id == "west" else 1, frame)
        out.append(judged)
        counters.judged.append(
            {
                "camera": cam_id,
                "track_id": tid,
                "global_id": gid,
                "score": round(sim, 4),
                "exit": exit_id,
                "frame": frame,
                "visit_start": start,
                "entering_person": entering,
                "exiting_person": source,
                "correct": judged.right,
            }
        )
    return out


def write_outputs(
    out: Path, report: SplitReport, hw: Rows, he: Rows, west: ViewCamera, east: ViewCamera, counters: Counters
) -> None:
    """Write ``west.txt``, ``east.txt`` and ``report.json`` into ``out`` (created if needed)."""
    out.mkdir(parents=True, exist_ok=True)
    write_mot(out / "west.txt", hw, west.scores)
    write_mot(out / "east.txt", he, east.scores)
    body = {
        **{k: getattr(report, k) for k in report.__dataclass_fields__},
        "lease_waits": counters.lease_waits,
        "lease_queued": counters.lease_queued,
        "lease_granted_late": counters.lease_granted_late,
        "lease_lapsed": counters.lease_lapsed,
        "matches": counters.judged,
        "decisions": counters.decisions,
        "exit_log": counters.exit_log,
        "track_truth": counters.track_truth,
        "tracks": counters.tracks,
    }
    (out / "report.json").write_text(json.dumps(body, indent=2), encoding="utf-8")
