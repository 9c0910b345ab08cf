"""An in-memory ``GalleryStore`` for one process (the split-view benchmark, tests, the embedded demo).

Same behaviour as the Redis store: retention by time, per-line index, one-to-one claim (one event loop, so
the check-and-delete in ``claim`` cannot interleave), an exit claimed or superseded is not stored again by a
second delivery of its handoff, and the identity lease (``campus_reid.core.lease``) with TTLs on the
callers' clock (``now_s``). Not shared between processes.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from campus_reid.core import lease
from campus_reid.core.lease import ClaimOutcome, Waiter
from campus_reid.core.matcher import ExitGallery
from campus_reid.core.ports import LineKey
from campus_reid.core.sketch import PREFILTER_TOP_N, sketch, top_by_sketch


@dataclass(frozen=True, slots=True)
class _Stored:
    gallery: ExitGallery
    sketch: npt.NDArray[np.float32]


class MemoryGalleryStore:
    """Exits in dictionaries; ``now_s`` of the reads decides what has expired."""

    def __init__(self, top_n: int = PREFILTER_TOP_N) -> None:
        self._lines: dict[LineKey, dict[str, _Stored]] = {}
        self._decisions: dict[str, str] = {}
        #: Exits claimed or superseded (kept for the process's life, like the decisions).
        self._gone: set[str] = set()
        self._top_n = top_n
        #: global id -> (holder track uid, expiry in epoch seconds)
        self._holders: dict[str, tuple[str, float]] = {}
        #: track uid -> when its ended marker expires
        self._ended: dict[str, float] = {}
        #: global id -> waiting entries by track uid, oldest first
        self._waiting: dict[str, OrderedDict[str, Waiter]] = {}
        self._revisions: dict[str, int] = {}

    async def put_exit(self, key: LineKey, exit_gallery: ExitGallery) -> None:
        """Index an exit under its line (a new array copy is kept); idempotent, and an exit claimed or
        superseded before is not indexed again."""
        if exit_gallery.exit_id in self._gone:
            return
        emb = np.array(exit_gallery.embeddings, dtype=np.float32)
        stored = ExitGallery(
            exit_gallery.exit_id,
            exit_gallery.global_id,
            exit_gallery.camera_id,
            exit_gallery.line,
            exit_gallery.exited_at_s,
            exit_gallery.retention_s,
            emb,
            exit_gallery.position_norm,
        )
        line = self._lines.setdefault(key, {})
        for old in [
            e
            for e, st in line.items()
            if st.gallery.global_id == exit_gallery.global_id and e != exit_gallery.exit_id
        ]:
            del line[old]  # the newest exit of an identity supersedes its older ones on this line
            self._gone.add(old)
        line[exit_gallery.exit_id] = _Stored(stored, sketch(emb))

    async def candidates(
        self, keys: Sequence[LineKey], entry_embeddings: npt.NDArray[np.float32], now_s: float
    ) -> list[ExitGallery]:
        """The best ``top_n`` live exits of ``keys`` by sketch."""
        live: list[_Stored] = []
        for key in keys:
            line = self._lines.get(key, {})
            gone = [e for e, s in line.items() if s.gallery.exited_at_s + s.gallery.retention_s <= now_s]
            for exit_id in gone:
                del line[exit_id]
            live.extend(line.values())
        entry_sketch = sketch(entry_embeddings)
        live = [s for s in live if s.sketch.shape == entry_sketch.shape]
        if not live:
            return []
        order = top_by_sketch(entry_sketch, np.stack([s.sketch for s in live]), self._top_n)
        return [live[i].gallery for i in order]

    async def claim(self, key: LineKey, exit_id: str) -> bool:
        """Remove the exit; True if it was there."""
        won = self._lines.get(key, {}).pop(exit_id, None) is not None
        if won:
            self._gone.add(exit_id)
        return won

    async def get_decision(self, entry_id: str) -> str | None:
        """The recorded outcome of an entry."""
        return self._decisions.get(entry_id)

    async def put_decision(self, entry_id: str, outcome_json: str, ttl_s: float) -> None:
        """Record an outcome (kept for the process's life; ``ttl_s`` is not enforced here)."""
        self._decisions[entry_id] = outcome_json

    # -- the identity lease ----------------------------------------------------------------------------
    def _holder(self, global_id: str, now_s: float) -> str | None:
        held = self._holders.get(global_id)
        if held is None:
            return None
        if held[1] <= now_s:
            return None  # lapsed (the sweep grants its waiters)
        return held[0]

    def _is_ended(self, uid: str, now_s: float) -> bool:
        until = self._ended.get(uid)
        return until is not None and until > now_s

    async def hold(self, global_id: str, holder: str, ttl_s: float, now_s: float) -> bool:
        """Make an exiting track the holder of its identity (``lease.may_hold``)."""
        if not lease.may_hold(self._holder(global_id, now_s), holder, self._is_ended(holder, now_s)):
            return False
        self._holders[global_id] = (holder, now_s + ttl_s)
        return True

    async def claim_identity(
        self, key: LineKey, exit_id: str, waiter: Waiter, overlapping: bool, now_s: float, hold: bool = True
    ) -> ClaimOutcome:
        """Claim the exit, then take its identity or wait for it (``lease.claim_outcome``); nothing while
        the entering track already waits for an identity (``lease.may_claim``)."""
        gid, me = waiter.global_id, waiter.holder
        if not lease.may_claim(self.waiting_for(me)):
            return "queued"
        if not await self.claim(key, exit_id):
            return "lost"
        ended = self._is_ended(me, now_s)
        outcome = lease.claim_outcome(self._holder(gid, now_s), me, ended, overlapping)
        if outcome == "waiting":
            self._waiting.setdefault(gid, OrderedDict())[me] = waiter
        elif lease.takes_hold(outcome, ended, overlapping, hold):
            self._holders[gid] = (me, now_s + waiter.lease_ttl_s)
        return outcome

    def _grant(self, global_id: str, now_s: float) -> list[Waiter]:
        queue = self._waiting.get(global_id)
        if not queue:
            self._waiting.pop(global_id, None)
            return []
        _, waiter = queue.popitem(last=False)
        if not queue:
            del self._waiting[global_id]
        self._holders[global_id] = (waiter.holder, now_s + waiter.lease_ttl_s)
        return [waiter]

    async def end_track(self, holder: str, global_id: str, ended_ttl_s: float, now_s: float) -> list[Waiter]:
        """Mark the track ended, drop it as a waiter, release its identity and grant the next waiter."""
        self._ended[holder] = now_s + ended_ttl_s
        for gid, queue in list(self._waiting.items()):
            queue.pop(holder, None)
            if not queue:
                del self._waiting[gid]
        if not lease.releases(self._holder(global_id, now_s), holder):
            return []
        del self._holders[global_id]
        return self._grant(global_id, now_s)

    async def grant_lapsed(self, now_s: float) -> list[Waiter]:
        """Grant the waiters of identities whose holder's TTL ran out."""
        out: list[Waiter] = []
        for gid in list(self._waiting):
            if self._holder(gid, now_s) is None:
                self._holders.pop(gid, None)
                out += self._grant(gid, now_s)
        for uid in [u for u, until in self._ended.items() if until <= now_s]:
            del self._ended[uid]
        return out

    async def next_revision(self, holder: str, ttl_s: float) -> int:
        """Revisions count up per track (kept for the process's life)."""
        self._revisions[holder] = self._revisions.get(holder, 0) + 1
        return self._revisions[holder]

    def waiting_for(self, holder: str) -> str | None:
        """The identity a track waits for, if any."""
        return next((gid for gid, queue in self._waiting.items() if holder in queue), None)

    def holder_of(self, global_id: str, now_s: float) -> str | None:
        """Who holds an identity now (for tests and the split-view report)."""
        return self._holder(global_id, now_s)
