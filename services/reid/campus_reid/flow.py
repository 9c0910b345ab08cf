"""The matching flow shared by the reid service and the split-view benchmark: store exits, match entries.

``store_exit`` indexes an exit handoff; ``match_entry`` gets the candidate exits of the entry's associated
lines from a ``GalleryStore``, lets the pure matcher decide, and claims the winner. If another instance
claimed it first, the flow asks again without it (at most ``MAX_CLAIM_ATTEMPTS`` times).

With the identity lease (``campus_reid.core.lease``): ``hold_exit`` makes an exiting track the holder of its
identity, ``match_entry_leased`` claims the winner and takes its identity or waits for it, and
``end_track`` releases what an ended track held and returns the entry granted the identity, if any.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
from campus_shared.codec import decode_embeddings
from campus_shared.config import LineRef
from campus_shared.schemas.v1 import HandoffMessage

from campus_reid.core.errors import ReidError
from campus_reid.core.lease import ClaimOutcome, Waiter, track_uid
from campus_reid.core.matcher import CandidateScore, ExitGallery, MatchDecision, MatchRule, decide
from campus_reid.core.ports import GalleryStore, IdentityStore, LineKey
from campus_reid.core.travel import TravelWindows

#: Claims tried per entry before giving up (each lost race removes one candidate).
MAX_CLAIM_ATTEMPTS = 3
#: The decision reason of an entry whose track already waits for an identity (it claimed nothing).
QUEUED = "queued"


@dataclass(frozen=True, slots=True, eq=False)
class EntryRequest:
    """An entering track to match.

    Attributes:
        entry_id: the entry handoff's message id.
        global_id: the entering track's own global id (kept when nothing matches).
        camera_id, line: where it entered.
        associated: the exit lines it may come from (with the embedding model).
        entered_at_s: when it crossed, UTC epoch seconds.
        embeddings: ``(K, D)`` float32 embeddings of its first samples.
        position_norm: where along its line it crossed (0 = start, 1 = end), if known.
        holder: the entering track's uid (its handoffs' ``track_uid``; empty for a tracker that does not
            report ends: such a track never holds an identity).
        lease_ttl_s: the lease TTL of the entering track once it holds an identity.
        overlapping: the associated lines declared overlapping with the entry's (no lease across them).
        captured_at: the entry's capture time, ISO 8601 UTC (kept with a waiting entry).
    """

    entry_id: str
    track_id: int
    global_id: str
    camera_id: str
    line: str
    associated: tuple[LineKey, ...]
    entered_at_s: float
    embeddings: npt.NDArray[np.float32]
    position_norm: float | None = None
    holder: str = ""
    lease_ttl_s: float = 60.0
    overlapping: frozenset[LineKey] = field(default_factory=frozenset)
    captured_at: str = ""


def _vectors(msg: HandoffMessage) -> npt.NDArray[np.float32]:
    try:
        return decode_embeddings(msg.embeddings_f16_b64, msg.embedding_dim, msg.embedding_count)
    except ValueError as exc:
        raise ReidError(f"handoff {msg.message_id}: {exc}") from exc


def exit_from_message(msg: HandoffMessage, retention_s: float | None = None) -> tuple[LineKey, ExitGallery]:
    """The store key and gallery of an exit handoff; ``retention_s`` (the reid service passes its camera's
    configured one) replaces the message's own."""
    if msg.kind != "exit" or msg.camera_id is None:
        raise ReidError(f"handoff {msg.message_id} is not an exit with a camera id")
    key = LineKey(msg.camera_id, msg.line_key, msg.embedding_model)
    gallery = ExitGallery(
        exit_id=msg.message_id,
        global_id=msg.global_id,
        camera_id=msg.camera_id,
        line=msg.line_key,
        exited_at_s=msg.captured_at.timestamp(),
        retention_s=msg.retention_s if retention_s is None else retention_s,
        embeddings=_vectors(msg),
        position_norm=msg.line_position_norm,
    )
    return key, gallery


def entry_from_message(
    msg: HandoffMessage, associated: tuple[LineRef, ...] | None = None, lease_ttl_s: float = 60.0
) -> EntryRequest:
    """The match request of an entry handoff, against ``associated`` (default: the lines it names; their
    ``overlapping`` flags say where no lease applies); ``lease_ttl_s`` is its camera's lease TTL."""
    if msg.kind != "entry" or msg.camera_id is None:
        raise ReidError(f"handoff {msg.message_id} is not an entry with a camera id")
    refs = msg.associated if associated is None else associated
    keys = tuple(LineKey(ref.camera_id, ref.line_id, msg.embedding_model) for ref in refs)
    overlapping = frozenset(
        LineKey(ref.camera_id, ref.line_id, msg.embedding_model) for ref in refs if ref.overlapping
    )
    return EntryRequest(
        entry_id=msg.message_id,
        track_id=msg.track_id,
        global_id=msg.global_id,
        camera_id=msg.camera_id,
        line=msg.line_key,
        associated=keys,
        entered_at_s=msg.captured_at.timestamp(),
        embeddings=_vectors(msg),
        position_norm=msg.line_position_norm,
        holder=msg.track_uid or "",
        lease_ttl_s=lease_ttl_s,
        overlapping=overlapping,
        captured_at=msg.captured_at.isoformat(),
    )


async def store_exit(store: GalleryStore, key: LineKey, gallery: ExitGallery) -> None:
    """Index an exit (idempotent for a redelivered handoff: same id, same key)."""
    await store.put_exit(key, gallery)


async def hold_exit(store: IdentityStore, msg: HandoffMessage, lease_ttl_s: float) -> bool:
    """Make the exiting track the holder of its identity (it is live until its tracker ends it); False
    when another live track holds it, or the track already ended. An exit without ``track_uid`` (a tracker
    that does not report ends) holds nothing and is not refused (True)."""
    if not msg.track_uid:
        return True
    return await store.hold(msg.global_id, msg.track_uid, lease_ttl_s, msg.captured_at.timestamp())


@dataclass(frozen=True, slots=True)
class EntryOutcome:
    """A leased entry's outcome: the decision, and what the lease gave a match (``None``: no match)."""

    decision: MatchDecision
    lease: ClaimOutcome | None = None
    waiter: Waiter | None = None


async def match_entry(
    store: GalleryStore,
    entry: EntryRequest,
    rule: MatchRule,
    windows: TravelWindows | None = None,
    held: frozenset[str] = frozenset(),
) -> MatchDecision:
    """Decide which exit ``entry`` continues and claim it; ``matched`` is ``None`` if none or races lost
    (no identity lease: the plain claim of tests and tools that keep no lease).

    With ``windows``, each line pair's learned travel window applies, and a confirmed match teaches it.
    ``held``: identities live tracks hold, as the caller knows them (``decide``); an entry whose best
    candidate is one is ``held`` and claims nothing. The service and the split view hold identities with the
    lease instead (``match_entry_leased``), which passes no ``held``.
    """

    async def claim(key: LineKey, won: CandidateScore) -> bool:
        return await store.claim(key, won.exit_id)

    return await _match(store, entry, rule, claim, windows, held)


async def match_entry_leased(
    store: IdentityStore, entry: EntryRequest, rule: MatchRule, windows: TravelWindows | None = None
) -> EntryOutcome:
    """Decide which exit ``entry`` continues, claim it and take its identity, or wait for the identity
    while another live track holds it (``EntryOutcome.lease`` is ``waiting``; ``waiter`` is what
    ``end_track`` hands back when it is granted). ``windows``: as ``match_entry``'s (a claimed match
    teaches them, granted at once or waiting). While the entering track already waits for an identity (an
    earlier entry of it claimed an exit held elsewhere), the entry claims nothing: ``lease`` is ``queued``
    and the decision's reason ``queued`` (``lease.may_claim``)."""
    taken: list[tuple[ClaimOutcome, Waiter]] = []

    async def claim(key: LineKey, won: CandidateScore) -> bool | None:
        waiter = Waiter(
            entry_id=entry.entry_id,
            holder=entry.holder or f"{entry.camera_id}-{entry.track_id}",
            camera_id=entry.camera_id,
            track_id=entry.track_id,
            global_id=won.global_id,
            exit_id=won.exit_id,
            from_camera_id=won.camera_id,
            from_line=won.line,
            similarity=max(-1.0, min(1.0, won.score)),
            travel_s=max(0.0, won.travel_s),
            captured_at=entry.captured_at,
            lease_ttl_s=entry.lease_ttl_s,
        )
        outcome = await store.claim_identity(
            key, won.exit_id, waiter, key in entry.overlapping, entry.entered_at_s, hold=bool(entry.holder)
        )
        if outcome == "lost":
            return False
        if outcome == "queued":
            return None
        taken.append((outcome, waiter))
        return True

    decision = await _match(store, entry, rule, claim, windows)
    if decision.reason == QUEUED:
        return EntryOutcome(decision, "queued")
    if decision.matched is None or not taken:
        return EntryOutcome(decision)
    return EntryOutcome(decision, *taken[-1])


async def end_track(store: IdentityStore, msg: HandoffMessage, ended_ttl_s: float) -> list[Waiter]:
    """An ended track releases the identity it held; the entry waiting for it, if any, is granted."""
    camera = msg.camera_id or ""
    uid = track_uid(camera, msg.track_id, msg.track_uid)
    return await store.end_track(uid, msg.global_id, ended_ttl_s, msg.captured_at.timestamp())


async def _match(
    store: GalleryStore,
    entry: EntryRequest,
    rule: MatchRule,
    claim: Callable[[LineKey, CandidateScore], Awaitable[bool | None]],
    windows: TravelWindows | None = None,
    held: frozenset[str] = frozenset(),
) -> MatchDecision:
    lost: set[str] = set()
    decision = MatchDecision(None)
    learned = None if windows is None else windows.windows_for(entry.camera_id, entry.line)
    for _ in range(MAX_CLAIM_ATTEMPTS):
        cands = await store.candidates(entry.associated, entry.embeddings, entry.entered_at_s)
        cands = [c for c in cands if c.exit_id not in lost and c.global_id != entry.global_id]
        decision = decide(
            entry.embeddings, entry.entered_at_s, cands, rule, entry.position_norm, learned, held
        )
        if decision.matched is None:
            return decision
        won = decision.matched
        key = next(
            (k for k in entry.associated if (k.camera_id, k.line) == _camera_line(cands, won.exit_id)),
            None,
        )
        claimed = False if key is None else await claim(key, won)
        if claimed is None:  # it took nothing, and no other exit may be tried (``lease.may_claim``)
            return replace(decision, matched=None, reason=QUEUED)
        if claimed:
            if windows is not None:
                windows.observe(entry.camera_id, entry.line, decision)
            return decision
        lost.add(won.exit_id)
    return replace(decision, matched=None, reason="claimed_elsewhere")


def _camera_line(cands: list[ExitGallery], exit_id: str) -> tuple[str, str]:
    for c in cands:
        if c.exit_id == exit_id:
            return c.camera_id, c.line
    raise ReidError(f"exit {exit_id} is not among the candidates")
