"""Exit and entry handoffs through associated lines, and global identities (pure; time is an argument).

- **Global ids**: every track has one from birth, ``<camera>-<track_id>-<epoch>`` (the epoch is the
  tracker's start, given by the caller, so a restarted tracker never repeats an id); an ``identity`` from the
  reid service replaces it with the matched exit's global id.
- **Exit**: a track crossing a handoff line in its exit direction is handed off with its last K samples.
- **Entry**: a track crossing a handoff line in the other direction is held until it has its first K samples
  or ``entry_timeout_s`` passed since the crossing (then it goes with what it has, at least one sample); a
  track that ends while held goes at once if it has a sample.
- **Coming back**: a track that left through a handoff line and crosses one inward again is sent with the
  first K samples taken *since that crossing* (same wait and timeout), not with its first K: it is matched
  on what it looks like now. Either the person turned back (and nothing on the other camera matches, so
  it keeps its id) or, when another person's box took the track over at the frame's edge (one leaving
  where another enters), the newcomer is matched as the newcomer instead of with the leaver's samples.
- **Entry retry**: an entry that got no identity (its global id is still its own) ``retry_after_s`` after it
  was sent is sent again, with the track's *latest* K samples, once it has ``retry_min_new_samples`` new
  ones (at most ``entry_retries`` times). The first samples of an entering track are often its worst: taken
  right at the frame's edge, half in view, or while it still overlaps someone; a few seconds later the
  person is fully in view. The retry keeps the crossing time and point, so the reid service's travel-time
  and position checks are unchanged, and it has a new message id (a new entry, not a redelivery).

- **Ended past the line**: a track that ends while on the exit side of a handoff line without ever having
  crossed one (it was first seen already past the line: between the line and the frame's edge) is handed
  off as an exit when it ends, with its last K samples and the time and point it was last seen there;
  otherwise nobody would ever be a candidate for its entry on the next camera (``exit_sides`` tells the
  planner where each track is). As an entry waits for its K samples or ``entry_timeout_s``, such a track
  needs K samples or to have been past the line that long: a fragment (a person's track broken at the
  frame's edge, the person's other track exits too) would only make the next camera's entry ambiguous.
- **First seen past the line** (``born_entries``, off by default): a track first seen on the exit side of
  a handoff line (between the line and the frame's edge: the person came in from the far side and the
  tracker first picked them up there) is held as an entry from its first frame, as if it had crossed there
  (same wait and timeout; its first frame's time and point along the line). A person who only looks in
  from the edge and walks back never crosses the line inward, so otherwise they send no entry at all. If
  the track then crosses the line inward while that entry is still held, the crossing's time and point
  replace it; once it was sent, the crossing sends no second entry. A track that ends before it had K
  samples or ``entry_timeout_s`` passed sends none: such a fragment (the person's track broken at the
  frame's edge) would claim the exit that the person's own next track needs.
- **End**: a track that took part in a handoff (it sent an exit or an entry) and ends is reported with an
  ``end`` request (no samples) after anything else due for it, so the reid service releases the global id
  it held (the identity lease: a global id is held by at most one live track at a time, docs/REID.md).
- **Revisions**: an identity carries its assignment revision; a track takes one only if it is newer than
  the one it took last (a late grant or a correction supersedes an earlier answer, never the reverse).

The planner only decides; the service turns each :class:`HandoffRequest` into a ``HandoffMessage``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from campus_shared.config import CameraConfig, LineRef
from campus_shared.geometry import signed_line_distances

from campus_tracker.core.appearance import AppearanceBank
from campus_tracker.core.drift import DEFAULT_MIN_REFERENCE, DriftConfig, DriftMonitor
from campus_tracker.core.errors import TrackerInputError

F32 = npt.NDArray[np.float32]

#: Default wait for an entry's first K samples, seconds after the crossing (``ReidSettings.entry_timeout_s``).
DEFAULT_ENTRY_TIMEOUT_S = 3.0
#: Default number of retries of an entry that got no identity. Off: on the PETS09 split view (the only
#: footage with identities) a retry found no right match the first try had missed and made one more wrong
#: one between look-alikes (docs/benchmarks/70_reid.md); with the lease and identity splits it helped one
#: tuning geometry's recall and cost it pair precision (docs/benchmarks/71_handoff.md; the same again once
#: the lease refused a waiting track's retry a second exit, lease.may_claim); a deployment can turn it on.
DEFAULT_ENTRY_RETRIES = 0
#: Default for entries of tracks first seen past a handoff line. Off: on the split view it raised one
#: tuning geometry's handoff recall (0:300|400:768, 0.552 -> 0.621) and changed no other tuning score, but
#: on the held-out geometries it made wrong handoffs (a person coming out from behind another one next to
#: the line is first seen past it, and their first samples are of both): handoff precision 0.917 -> 0.846
#: on 0:224|288:768, pair precision down on three of four (docs/benchmarks/71_handoff.md).
DEFAULT_BORN_ENTRIES = False
#: Default wait after an entry was sent before it is retried, seconds (the reid service answers in
#: milliseconds, so an identity that has not come by then is not coming).
DEFAULT_RETRY_AFTER_S = 2.0
#: Default new samples a track needs (since its last entry) before a retry: a retry with the same samples
#: would get the same answer.
DEFAULT_RETRY_MIN_NEW_SAMPLES = 5


def drift_config(config: CameraConfig) -> DriftConfig | None:
    """The drift check a camera runs (``reid.drift_min_similarity``, the newest ``samples_k`` samples as the
    reference; ``None``: off; docs/REID.md)."""
    r = config.reid
    reference = max(r.samples_k, DEFAULT_MIN_REFERENCE)
    if r.drift_min_similarity is None:
        return None
    return DriftConfig(min_similarity=r.drift_min_similarity, reference=reference)


#: Where a track is: ``(handoff line name, position along it)`` when its foot point is on the line's exit
#: side (within the line's extent), else ``None``.
ExitSide = tuple[str, float] | None


def exit_sides(config: CameraConfig, feet_norm: Mapping[int, tuple[float, float]]) -> dict[int, ExitSide]:
    """For each track's foot point (normalised image coordinates), the associated handoff line on whose exit
    side it is, between the line's ends, and where along the line (0 = start, 1 = end); else ``None``."""
    lines = [ln for ln in config.lines if ln.handoff and ln.associations]
    out: dict[int, ExitSide] = {}
    if not lines or not feet_norm:
        return dict.fromkeys(feet_norm)
    tids = list(feet_norm)
    pts = np.asarray([feet_norm[t] for t in tids], dtype=np.float64).reshape(-1, 2)
    starts = np.asarray([ln.start for ln in lines], dtype=np.float64)
    ends = np.asarray([ln.end for ln in lines], dtype=np.float64)
    d = signed_line_distances(pts, starts, ends)  # (N, L), > 0: right of start -> end
    seg = ends - starts
    pos = ((pts[:, None, :] - starts[None]) * seg[None]).sum(axis=2) / np.maximum(
        (seg * seg).sum(axis=1), 1e-12
    )
    for i, tid in enumerate(tids):
        out[tid] = None
        for j, ln in enumerate(lines):
            past = d[i, j] > 0.0 if ln.exit_direction == "left_to_right" else d[i, j] < 0.0
            if past and 0.0 <= pos[i, j] <= 1.0:
                out[tid] = (ln.name, float(pos[i, j]))
                break
    return out


@dataclass(frozen=True, slots=True)
class HandoffCrossing:
    """A track crossing a handoff line (from a scene ``line_crossed`` event with ``handoff`` set)."""

    track_id: int
    line: str
    is_exit: bool
    t_s: float
    #: Where along the line it crossed (0 = the line's start, 1 = its end), if known.
    position_norm: float | None = None


@dataclass(frozen=True, slots=True, eq=False)
class HandoffRequest:
    """A handoff to publish.

    Attributes:
        kind: ``exit`` or ``entry``.
        track_id: the local track.
        global_id: its global id at this moment.
        line: the handoff line crossed.
        associated: the other cameras' lines this one is associated with.
        t_s: when it crossed, seconds on the caller's clock.
        embeddings: ``(K, D)`` float32 unit embeddings (last K for an exit, first K for an entry; none for
            an end).
        position_norm: where along the line it crossed (0 = start, 1 = end), if known.
        track_uid: the track uid the handoff is for when it is not the track's current one (the ``end``
            of an identity the track had before a split); empty: the track's current uid.
    """

    kind: Literal["exit", "entry", "end"]
    track_id: int
    global_id: str
    line: str
    associated: tuple[LineRef, ...]
    t_s: float
    embeddings: F32
    position_norm: float | None = None
    track_uid: str = ""


class GlobalIds:
    """Global identities of one camera's tracks: ``<camera>-<track_id>-<epoch>`` until an identity arrives.

    Args:
        camera_id: the camera (part of every id it mints, so two cameras never mint the same id).
        epoch: distinguishes runs of the same camera (e.g. the tracker's start time in seconds).
    """

    def __init__(self, camera_id: str, epoch: int) -> None:
        self.camera_id = camera_id
        self.epoch = epoch
        self._assigned: dict[int, str] = {}
        self._revision: dict[int, int] = {}
        #: Track -> how often its identity was split (``split``); 0 for most tracks.
        self._splits: dict[int, int] = {}

    def own(self, track_id: int) -> str:
        """The id minted for a track: at birth ``<camera>-<track>-<epoch>``, after its n-th identity split
        ``<camera>-<track>.<n>-<epoch>`` (also its track uid, the lease's holder name)."""
        n = self._splits.get(track_id, 0)
        return f"{self.camera_id}-{track_id}{f'.{n}' if n else ''}-{self.epoch}"

    def born(self, track_id: int) -> str:
        """The id the track was born with (before any split)."""
        return f"{self.camera_id}-{track_id}-{self.epoch}"

    def split(self, track_id: int) -> tuple[str, str]:
        """Give the track a fresh identity (its box now shows another person): a new own id, no assignment,
        no revision; returns the track uid and global id it had."""
        before = self.own(track_id), self.of(track_id)
        self._splits[track_id] = self._splits.get(track_id, 0) + 1
        self._assigned.pop(track_id, None)
        self._revision.pop(track_id, None)
        return before

    def of(self, track_id: int) -> str:
        """The track's current global id."""
        return self._assigned.get(track_id, self.own(track_id))

    def assign(self, track_id: int, global_id: str, revision: int = 0) -> bool:
        """Take the global id given by the reid service, unless the track already took a newer or equal
        assignment ``revision`` (0: unversioned, always taken). True if taken."""
        if revision > 0:
            if revision <= self._revision.get(track_id, 0):
                return False
            self._revision[track_id] = revision
        self._assigned[track_id] = global_id
        return True

    def revision(self, track_id: int) -> int:
        """The assignment revision the track took last (0: none, or unversioned)."""
        return self._revision.get(track_id, 0)

    def drop(self, track_ids: Iterable[int]) -> None:
        """Forget ended tracks."""
        for tid in track_ids:
            self._assigned.pop(tid, None)
            self._revision.pop(tid, None)
            self._splits.pop(tid, None)


@dataclass(slots=True)
class _Pending:
    line: str
    t_s: float
    position_norm: float | None
    #: Samples the track had at the crossing, for a track coming back in after an exit (its entry is
    #: the samples taken from the crossing on); ``None`` for a first entry (the track's first K).
    samples_before: int | None = None
    #: Held since the track's first frame, past the line (no crossing seen).
    born: bool = False


@dataclass(slots=True)
class _Sent:
    """An entry already sent, kept for a retry until the track has an identity or ends."""

    line: str
    t_s: float
    position_norm: float | None
    sent_at_s: float
    samples_then: int
    retries_left: int


class HandoffPlanner:
    """Turns handoff-line crossings into exit / entry requests for one camera.

    Args:
        associations: handoff line name -> the lines of other cameras it is associated with.
        samples_k: samples per handoff (first K for an entry).
        entry_timeout_s: longest wait for an entry's K samples after its crossing.
        entry_retries: how often an entry that got no identity is sent again (0: never).
        retry_after_s: seconds after an entry was sent before it may be retried.
        retry_min_new_samples: samples the track must have gained since its last entry before a retry.
        drift: the appearance drift check (``campus_tracker.core.drift``): a track whose new samples show
            another person gets a fresh identity there (``None``: off).
        born_entries: a track first seen past a handoff line is held as an entry from there (see the module
            doc; needs the ``sides`` of ``step``; off by default, ``DEFAULT_BORN_ENTRIES``).
    """

    def __init__(
        self,
        associations: Mapping[str, tuple[LineRef, ...]],
        samples_k: int,
        entry_timeout_s: float = DEFAULT_ENTRY_TIMEOUT_S,
        entry_retries: int = DEFAULT_ENTRY_RETRIES,
        retry_after_s: float = DEFAULT_RETRY_AFTER_S,
        retry_min_new_samples: int = DEFAULT_RETRY_MIN_NEW_SAMPLES,
        drift: DriftConfig | None = None,
        born_entries: bool = DEFAULT_BORN_ENTRIES,
    ) -> None:
        if samples_k < 1 or entry_timeout_s <= 0.0:
            raise TrackerInputError("samples_k must be >= 1 and entry_timeout_s > 0")
        if entry_retries < 0 or retry_after_s <= 0.0 or retry_min_new_samples < 1:
            raise TrackerInputError("entry_retries >= 0, retry_after_s > 0 and retry_min_new_samples >= 1")
        self.associations = dict(associations)
        self.samples_k = samples_k
        self.entry_timeout_s = entry_timeout_s
        self.entry_retries = entry_retries
        self.retry_after_s = retry_after_s
        self.retry_min_new_samples = retry_min_new_samples
        self._pending: dict[int, _Pending] = {}
        self._sent: dict[int, _Sent] = {}
        self._exited: set[int] = set()
        #: Tracks that sent an exit or an entry: their end is reported (the reid service's lease).
        self._involved: set[int] = set()
        self._drift = None if drift is None else DriftMonitor(drift)
        #: Samples of each track the drift check has seen.
        self._seen: dict[int, int] = {}
        #: ``(track id, time its first drifted sample was seen)`` of the identities split in the last step.
        self.splits: tuple[tuple[int, float], ...] = ()
        #: Track -> (line, position, since, last time) where it was last seen on a handoff line's exit side,
        #: and since when it has been there.
        self._past: dict[int, tuple[str, float, float, float]] = {}
        #: Tracks that crossed a handoff line inward or outward in their current visit.
        self._crossed: set[int] = set()
        self.born_entries = born_entries
        #: Tracks seen so far (``sides``) and when each was last seen (to tell a track's first frame).
        self._known: dict[int, float] = {}
        #: Tracks first seen past a handoff line whose entry from there went out (none again at a crossing).
        self._born_sent: set[int] = set()

    @classmethod
    def from_config(cls, config: CameraConfig) -> HandoffPlanner:
        """A planner for the handoff lines of a camera config that have associations."""
        assoc = {ln.name: ln.associations for ln in config.lines if ln.handoff and ln.associations}
        return cls(assoc, config.reid.samples_k, config.reid.entry_timeout_s, drift=drift_config(config))

    @property
    def pending_track_ids(self) -> tuple[int, ...]:
        """Tracks whose entry is waiting for samples."""
        return tuple(self._pending)

    @property
    def retry_track_ids(self) -> tuple[int, ...]:
        """Tracks whose sent entry may still be retried."""
        return tuple(self._sent)

    def step(
        self,
        t_s: float,
        crossings: Sequence[HandoffCrossing],
        appearance: AppearanceBank,
        ids: GlobalIds,
        ended_ids: Iterable[int] = (),
        sides: Mapping[int, ExitSide] | None = None,
    ) -> tuple[HandoffRequest, ...]:
        """The handoffs due this frame (after ``appearance`` got this frame's samples); ``sides``: where
        this frame's tracks are (``exit_sides``; without it no track is handed off as ended past the line)."""
        out: list[HandoffRequest] = self._check_drift(t_s, appearance, ids)
        for tid, side in (sides or {}).items():
            first = tid not in self._known
            self._known[tid] = t_s
            if first and side is not None and self.born_entries and side[0] in self.associations:
                self._pending[tid] = _Pending(side[0], t_s, side[1], born=True)
            if side is None:
                self._past.pop(tid, None)
            else:
                prev = self._past.get(tid)
                since = prev[2] if prev is not None and prev[0] == side[0] else t_s
                self._past[tid] = (side[0], side[1], since, t_s)
        for cr in crossings:
            assoc = self.associations.get(cr.line)
            if assoc is None:
                continue
            self._crossed.add(cr.track_id)
            if cr.is_exit:
                self._pending.pop(cr.track_id, None)
                self._sent.pop(cr.track_id, None)
                self._exited.add(cr.track_id)
                emb = appearance.last_samples(cr.track_id)
                if emb.shape[0]:
                    self._involved.add(cr.track_id)
                    out.append(
                        HandoffRequest(
                            "exit",
                            cr.track_id,
                            ids.of(cr.track_id),
                            cr.line,
                            assoc,
                            cr.t_s,
                            emb,
                            cr.position_norm,
                        )
                    )
            else:
                if cr.track_id in self._born_sent and cr.track_id not in self._exited:
                    continue  # its entry from where it was first seen went out: no second one
                self._sent.pop(cr.track_id, None)
                before = appearance.samples(cr.track_id) if cr.track_id in self._exited else None
                self._pending[cr.track_id] = _Pending(cr.line, cr.t_s, cr.position_norm, before)
        ended = set(ended_ids)
        out += self._ended_past_line(ended, appearance, ids)
        self._exited -= ended
        self._born_sent -= ended
        if self._drift is not None:
            self._drift.drop(ended)
            for tid in ended:
                self._seen.pop(tid, None)
        out += self._retries(t_s, appearance, ids, ended)
        for tid, p in list(self._pending.items()):
            n = appearance.samples(tid) - (p.samples_before or 0)
            # a track first seen past the line counts the time it was seen (not its time lost in the buffer)
            waited = (self._known.get(tid, t_s) if p.born else t_s) - p.t_s
            due = n >= self.samples_k or waited >= self.entry_timeout_s or tid in ended
            if not due:
                continue
            if p.born and n < self.samples_k and waited < self.entry_timeout_s:
                del self._pending[tid]  # it ended that soon: a fragment (as for exits of tracks ended past
                continue  # the line), whose entry would claim the exit its person's own track needs
            if n <= 0:
                if tid in ended:
                    del self._pending[tid]
                continue  # keep waiting for a first sample
            del self._pending[tid]
            if p.born:
                self._born_sent.add(tid)
            if p.samples_before is None:
                emb = appearance.first_samples(tid)
            else:  # back in after an exit: what it looks like now, not on its first visit
                emb = appearance.last_samples(tid)[-min(n, self.samples_k) :]
            self._involved.add(tid)
            out.append(
                HandoffRequest(
                    "entry", tid, ids.of(tid), p.line, self.associations[p.line], p.t_s, emb, p.position_norm
                )
            )
            if self.entry_retries > 0 and tid not in ended:
                self._sent[tid] = _Sent(
                    p.line, p.t_s, p.position_norm, t_s, appearance.samples(tid), self.entry_retries
                )
        for tid in ended:
            self._known.pop(tid, None)
        for tid in sorted(ended & self._involved):
            self._involved.discard(tid)
            out.append(HandoffRequest("end", tid, ids.of(tid), "", (), t_s, np.zeros((0, 0), np.float32)))
        return tuple(out)

    def _ended_past_line(
        self, ended: set[int], appearance: AppearanceBank, ids: GlobalIds
    ) -> list[HandoffRequest]:
        """Exits of ended tracks last seen past a handoff line that never crossed one in their visit."""
        out: list[HandoffRequest] = []
        for tid in sorted(ended):
            past = self._past.pop(tid, None)
            crossed = tid in self._crossed
            self._crossed.discard(tid)
            if past is None or crossed or tid in self._exited:
                continue
            line, pos, since, at = past
            if appearance.samples(tid) < self.samples_k and at - since < self.entry_timeout_s:
                continue  # a fragment (a person's track broken at the frame's edge) is no witness
            emb = appearance.last_samples(tid)
            self._involved.add(tid)
            out.append(HandoffRequest("exit", tid, ids.of(tid), line, self.associations[line], at, emb, pos))
        return out

    def _check_drift(self, t_s: float, appearance: AppearanceBank, ids: GlobalIds) -> list[HandoffRequest]:
        """Feed the tracks' new samples to the drift check; split the identity of a track that drifted (an
        ``end`` of the identity it had, when it took part in a handoff, so reid releases it)."""
        splits: list[tuple[int, float]] = []
        out: list[HandoffRequest] = []
        if self._drift is None:
            self.splits = ()
            return out
        for tid in appearance.track_ids():
            n = appearance.samples(tid)
            new = n - self._seen.get(tid, 0)
            self._seen[tid] = n
            if new <= 0:
                continue
            at = self._drift.observe(tid, t_s, appearance.last_samples(tid)[-new:])
            if at is None:
                continue
            uid, gid = ids.split(tid)
            appearance.restart(tid, self._drift.config.window)
            self._seen[tid] = appearance.samples(tid)
            splits.append((tid, at))
            self._exited.discard(tid)
            self._crossed.discard(tid)
            self._sent.pop(tid, None)
            pending = self._pending.get(tid)
            if pending is not None:
                pending.samples_before = None  # its entry waits for the new identity's own samples
            if tid in self._involved:
                self._involved.discard(tid)
                empty = np.zeros((0, 0), np.float32)
                out.append(HandoffRequest("end", tid, gid, "", (), t_s, empty, track_uid=uid))
        self.splits = tuple(splits)
        return out

    def _retries(
        self, t_s: float, appearance: AppearanceBank, ids: GlobalIds, ended: set[int]
    ) -> list[HandoffRequest]:
        """Entries sent earlier that got no identity and now have enough new samples: send them again."""
        out: list[HandoffRequest] = []
        for tid, s in list(self._sent.items()):
            if tid in ended or ids.of(tid) != ids.own(tid):
                del self._sent[tid]  # ended, or matched: nothing to retry
                continue
            n = appearance.samples(tid)
            if t_s - s.sent_at_s < self.retry_after_s or n - s.samples_then < self.retry_min_new_samples:
                continue
            emb = appearance.last_samples(tid)
            out.append(
                HandoffRequest(
                    "entry", tid, ids.of(tid), s.line, self.associations[s.line], s.t_s, emb, s.position_norm
                )
            )
            s.retries_left -= 1
            s.sent_at_s, s.samples_then = t_s, n
            if s.retries_left <= 0:
                del self._sent[tid]
        return out
