"""The split view's handoffs through the reid service's own matching code (``campus_reid.flow``), on an
in-memory gallery store with the identity lease (``campus_reid.core.lease``); what went through is kept for
the report.

As the services publish them: an exit makes its track the holder of its global id until the tracker ends the
track (``end``); an entry that matched an identity still held waits and gets it when the holder ends (or its
lease lapses), so no global id is on two live tracks at once.

The files keep the benchmark's convention that an identity covers the visit of the track whose entry got
it (also its rows before the identity arrived, which the services published with the track's own id), but
never a frame at or before the last one the identity was shown on another track: the retroactive cover is
cut where it would put one person in two places (``ViewCamera.shown``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from campus_reid.adapters.memory_store import MemoryGalleryStore
from campus_reid.core.lease import Waiter, lease_ttl_s
from campus_reid.core.matcher import ExitGallery, MatchDecision, MatchRule
from campus_reid.core.ports import LineKey
from campus_reid.core.travel import TravelWindows
from campus_reid.flow import EntryRequest, match_entry_leased, store_exit
from campus_shared.config import element_id
from campus_tracker.core.handoff import HandoffRequest

from campus_tools.splitview.views import ViewCamera

#: The benchmark's clock starts here (UTC epoch seconds), so retention and travel times are real seconds.
EPOCH_S = 1_700_000_000.0
#: Candidates of an entry decision kept in the report (best first).
DECISION_CANDIDATES = 5
#: How long an ended track is remembered by the lease (the reid service's ``ended_ttl_s`` default), seconds.
ENDED_TTL_S = 600.0


@dataclass(slots=True)
class Counters:
    """Handoff traffic of a run."""

    exits: int = 0
    entries: int = 0
    #: (entering camera, entering track, global id taken, score, exit id ``<camera>-<track>-<frame>``,
    #: frame of the match, first frame of the entering visit)
    matches: list[tuple[str, int, str, float, str, int, int]] = field(default_factory=list)
    #: The matches with the true person of both tracks (filled by ``score``).
    judged: list[dict[str, Any]] = field(default_factory=list)
    decisions: list[dict[str, Any]] = field(default_factory=list)
    exit_log: list[dict[str, Any]] = field(default_factory=list)
    ends: int = 0
    #: entries that matched an identity still held by a live track (they waited), and how they ended up
    lease_waits: int = 0
    #: entries of a track already waiting for an identity (retries): they claimed nothing
    lease_queued: int = 0
    lease_granted_late: int = 0
    lease_lapsed: int = 0
    #: ``"<camera>-<track>"`` -> the true person the track covers most (filled by ``score``).
    track_truth: dict[str, int] = field(default_factory=dict)
    #: ``"<camera>-<track>"`` -> its first / last frame, global id, and frames matched per true person
    #: (filled by ``score``; what ``campus_tools.splitdiag`` reads).
    tracks: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: Whether an exit's track holds its identity through the lease, so an entry matched to it waits until
    #: the track ends (``--hold-identities``; off: every line pair is treated as ``overlapping``).
    hold: bool = True


def _lease_ttl_s(cam: ViewCamera) -> float:
    return lease_ttl_s(cam.config.tracker.track_buffer_s, cam.config.reid.lease_hold_s)


async def handle_requests(
    cam: ViewCamera,
    requests: Sequence[HandoffRequest],
    store: MemoryGalleryStore,
    rule: MatchRule,
    counters: Counters,
    frame_index: int,
    cams: Mapping[str, ViewCamera],
    windows: TravelWindows | None = None,
) -> None:
    """Send one camera's handoffs through the reid flow; matched entries take the exit's global id (at
    once, or when the track holding it ends). ``cams``: every camera by id (a grant goes to the waiter's);
    ``windows``: the travel windows learned from confirmed handoffs, shared by both cameras."""
    for req in requests:
        if req.kind == "exit":
            await _send_exit(cam, req, store, counters, frame_index)
        elif req.kind == "entry":
            await _send_entry(cam, req, store, rule, counters, frame_index, windows)
        else:
            counters.ends += 1
            uid = req.track_uid or cam.ids.own(req.track_id)
            granted = await store.end_track(uid, req.global_id, ENDED_TTL_S, EPOCH_S + req.t_s)
            counters.lease_granted_late += len(granted)
            _apply_grants(granted, cams, counters, frame_index, windows)


async def sweep_leases(
    store: MemoryGalleryStore,
    t_s: float,
    counters: Counters,
    frame_index: int,
    cams: Mapping[str, ViewCamera],
    windows: TravelWindows | None = None,
) -> None:
    """Grant entries whose identity's holder lapsed (the service's periodic sweep, once a frame here)."""
    granted = await store.grant_lapsed(EPOCH_S + t_s)
    counters.lease_lapsed += len(granted)
    _apply_grants(granted, cams, counters, frame_index, windows)


def _apply_grants(
    granted: Sequence[Waiter],
    cams: Mapping[str, ViewCamera],
    counters: Counters,
    frame_index: int,
    windows: TravelWindows | None = None,
) -> None:
    for w in granted:
        cam = cams[w.camera_id]
        start = _take_identity(cam, w.track_id, w.global_id, frame_index)
        counters.matches.append(
            (w.camera_id, w.track_id, w.global_id, w.similarity, w.exit_id, frame_index, start)
        )


def _take_identity(cam: ViewCamera, track_id: int, global_id: str, frame_index: int) -> int:
    """The track carries ``global_id`` for its current visit, from its start or from the frame after the
    identity was last shown on another track, whichever is later (``frame_index``: the grant's frame); the
    frame it carries it from."""
    cam.ids.assign(track_id, global_id)
    visits = cam.visits.setdefault(track_id, [(0, None)])
    start = max(visits[-1][0], cam.shown.get(global_id, -1) + 1)
    if start == visits[-1][0]:
        visits[-1] = (start, global_id)
    else:
        visits.append((start, global_id))
    cam.shown[global_id] = frame_index
    return start


async def _send_exit(
    cam: ViewCamera, req: HandoffRequest, store: MemoryGalleryStore, counters: Counters, frame_index: int
) -> None:
    """Store an exit's gallery under its line (id ``<camera>-<track>-<frame>``); its track holds its id."""
    cam_id = cam.config.camera_id
    model = cam.config.detector.embedding_model
    counters.exits += 1
    exit_id = f"{cam_id}-{req.track_id}-{frame_index}"
    counters.exit_log.append({"exit": exit_id, "global_id": req.global_id, "position": req.position_norm})
    line_id = _line_id(cam, req.line)
    gallery = ExitGallery(
        exit_id,
        req.global_id,
        cam_id,
        line_id,
        EPOCH_S + req.t_s,
        cam.config.reid.retention_s,
        req.embeddings,
        req.position_norm,
    )
    if counters.hold:
        await store.hold(req.global_id, cam.ids.own(req.track_id), _lease_ttl_s(cam), EPOCH_S + req.t_s)
    await store_exit(store, LineKey(cam_id, line_id, model), gallery)


def _line_id(cam: ViewCamera, name: str) -> str:
    """The id of the camera's line called ``name`` (reid keys galleries by line id, as the service does)."""
    line = cam.config.line(name)
    return line.id if line is not None else element_id(name)


async def _send_entry(
    cam: ViewCamera,
    req: HandoffRequest,
    store: MemoryGalleryStore,
    rule: MatchRule,
    counters: Counters,
    frame_index: int,
    windows: TravelWindows | None = None,
) -> None:
    """Match an entry against the exits of its associated lines; a match gives the track the exit's id,
    at once or when the track holding it ends (``windows``: the learned travel windows)."""
    cam_id = cam.config.camera_id
    model = cam.config.detector.embedding_model
    counters.entries += 1
    entry = EntryRequest(
        entry_id=f"{cam_id}-{req.track_id}-{frame_index}-entry",
        track_id=req.track_id,
        global_id=req.global_id,
        camera_id=cam_id,
        line=_line_id(cam, req.line),
        associated=tuple(LineKey(r.camera_id, r.line_id, model) for r in req.associated),
        entered_at_s=EPOCH_S + req.t_s,
        embeddings=req.embeddings,
        position_norm=req.position_norm,
        holder=cam.ids.own(req.track_id),
        lease_ttl_s=_lease_ttl_s(cam),
        overlapping=frozenset(
            LineKey(r.camera_id, r.line_id, model)
            for r in req.associated
            if r.overlapping or not counters.hold
        ),
    )
    outcome = await match_entry_leased(store, entry, rule, windows)
    decision = outcome.decision
    record = _decision_record(cam_id, req, frame_index, decision)
    if outcome.lease == "waiting":
        counters.lease_waits += 1
        record["reason"] = "waiting"
    elif outcome.lease == "queued":
        counters.lease_queued += 1
    counters.decisions.append(record)
    if decision.matched is not None and outcome.lease == "granted":
        won = decision.matched
        start = _take_identity(cam, req.track_id, won.global_id, frame_index)
        counters.matches.append(
            (cam_id, req.track_id, won.global_id, won.score, won.exit_id, frame_index, start)
        )


def _decision_record(
    cam_id: str, req: HandoffRequest, frame_index: int, decision: MatchDecision
) -> dict[str, Any]:
    """An entry decision as ``report.json`` keeps it (the top candidates with their score and status)."""
    return {
        "camera": cam_id,
        "track_id": req.track_id,
        "frame": frame_index,
        "position": req.position_norm,
        "reason": decision.reason,
        "lead": decision.lead,
        "candidates": [
            {
                "global_id": c.global_id,
                "exit": c.exit_id,
                "score": round(c.score, 4),
                "mean": round(c.mean, 4),
                "median": round(c.median, 4),
                "mode": round(c.mode, 4),
                "travel_s": round(c.travel_s, 2),
                "status": c.status,
            }
            for c in decision.candidates[:DECISION_CANDIDATES]
        ],
    }
