"""One identity in one place: the identity lease (pure rules; the stores apply them atomically).

A global identity is held by at most one live track at a time, campus-wide (docs/REID.md). The holder is
named by its *track uid*, the id the track was born with (``<camera>-<track>-<epoch>``, unique across
tracker restarts). The store keeps one holder per global id, with a TTL as a safety net against a lost
``end``:

- an **exit** makes its track the holder of its global id (the track is still live: it walks on to the
  frame's edge and then stays in the tracker's buffer), unless another live track holds it;
- an **entry** that matched an exit takes the exit (it is claimed, so no other entry can take it) and then
  either gets the identity at once (nobody holds it, or it holds it itself) or **waits** until the holder
  ends; across a pair of lines declared ``overlapping`` (the cameras see the same ground) there is no lease;
- an **end** (the tracker ended a track that took part in a handoff) releases what the track holds and
  grants the identity to the first entry waiting for it; a track that ended is never made a holder or a
  waiter afterwards (its end may be handled before its last entry by another reid replica);
- a holder whose TTL ran out (its ``end`` was lost) is released by the store's sweep, which grants the
  waiting entry;
- only a track whose tracker reports ends holds an identity: its handoffs carry ``track_uid`` (a tracker
  from before the lease sends neither, and its tracks' identities are not held, as before).

The functions here decide; ``MemoryGalleryStore`` runs them directly and ``RedisGalleryStore`` runs the same
rules as Lua scripts (one script per step, so two reid replicas racing for one identity cannot both win).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Literal

#: Entry outcomes of the claim: ``granted`` (the identity is the entry's now), ``waiting`` (the exit is
#: the entry's, the identity still held by another live track), ``lost`` (another entry claimed the exit),
#: ``queued`` (the entering track already waits for an identity an earlier entry of it claimed: nothing
#: claimed, the earlier claim stands).
ClaimOutcome = Literal["granted", "waiting", "lost", "queued"]
#: Default time a track may stay live after it left through a handoff line before its lease lapses
#: without an ``end`` (``ReidSettings.lease_hold_s``), seconds: the walk from the line to the frame's edge.
DEFAULT_LEASE_HOLD_S = 30.0
#: The tracker's default lost-track buffer (``campus_tracker.core.TrackerConfig.track_buffer_s``), seconds,
#: used when a camera's config leaves ``tracker.track_buffer_s`` unset (a test keeps the two equal).
TRACKER_DEFAULT_BUFFER_S = 2.0


def lease_ttl_s(track_buffer_s: float | None, hold_s: float) -> float:
    """The lease's safety-net TTL for a track of a camera: how long it may stay live unseen (its tracker
    buffer) plus how long it may stay in view after its handoff (``hold_s``)."""
    buffer_s = TRACKER_DEFAULT_BUFFER_S if track_buffer_s is None else track_buffer_s
    return max(1.0, buffer_s + hold_s)


def track_uid(camera_id: str, track_id: int, uid: str | None) -> str:
    """The lease holder name of a track: the uid its handoffs carry, else ``<camera>-<track>`` (an older
    tracker; unique until that tracker restarts)."""
    return uid if uid else f"{camera_id}-{track_id}"


def may_hold(holder: str | None, me: str, me_ended: bool) -> bool:
    """Whether an exiting track ``me`` becomes (or stays) the holder of its identity."""
    return not me_ended and (holder is None or holder == me)


def may_claim(waiting_for: str | None) -> bool:
    """Whether an entry of a track may claim an exit: not while the track waits for an identity
    (``waiting_for``: the one an earlier entry of it waits for, if any). A retry of a waiting entry would
    otherwise claim a second exit, of another person, and the track would end up with whichever identity
    came first."""
    return waiting_for is None


def claim_outcome(holder: str | None, me: str, me_ended: bool, overlapping: bool) -> ClaimOutcome:
    """What an entry that just claimed an exit gets: the identity now, or a wait for its holder's end.

    ``me_ended``: the entering track already ended (it is granted without holding: nobody will see it).
    ``overlapping``: the exit's line and the entry's are declared overlapping (no lease across them).
    """
    if overlapping or me_ended or holder is None or holder == me:
        return "granted"
    return "waiting"


def takes_hold(outcome: ClaimOutcome, me_ended: bool, overlapping: bool, reports_end: bool = True) -> bool:
    """Whether a granted entry's track becomes the identity's holder (``reports_end``: its tracker sends
    ``end`` handoffs, i.e. its handoffs carry a track uid; a track whose end never comes holds nothing)."""
    return outcome == "granted" and not me_ended and not overlapping and reports_end


def releases(holder: str | None, me: str) -> bool:
    """Whether an ``end`` of ``me`` releases the identity (only its own holder releases it)."""
    return holder is not None and holder == me


@dataclass(frozen=True, slots=True)
class Waiter:
    """An entry waiting for an identity held elsewhere: what is published when it is granted.

    Attributes:
        entry_id: the entry handoff's message id.
        holder: the entering track's uid (the holder once granted).
        camera_id, track_id: the entering track.
        global_id: the identity it waits for.
        exit_id, from_camera_id, from_line: the exit it claimed.
        similarity, travel_s: the match's score and travel time.
        captured_at: the entry's capture time (ISO 8601, UTC).
        lease_ttl_s: the lease TTL of the entering track once it holds the identity.
    """

    entry_id: str
    holder: str
    camera_id: str
    track_id: int
    global_id: str
    exit_id: str
    from_camera_id: str
    from_line: str
    similarity: float
    travel_s: float
    captured_at: str
    lease_ttl_s: float

    def to_json(self) -> str:
        """The record as stored (JSON)."""
        return json.dumps(asdict(self), separators=(",", ":"))

    @classmethod
    def from_json(cls, raw: str | bytes) -> Waiter:
        """A stored record back (``ValueError`` if it is not one)."""
        try:
            data = json.loads(raw)
            return cls(**data)
        except (TypeError, json.JSONDecodeError) as exc:
            raise ValueError(f"not a waiter record: {exc}") from exc


@dataclass(frozen=True, slots=True)
class LeaseStats:
    """What the store did with leases in one call (added to the service's counters)."""

    released: int = 0
    granted: int = 0
    lapsed: int = 0
