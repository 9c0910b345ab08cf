"""Zone membership with hysteresis, and zone visits (enter / leave with dwell time).

A track's anchor (foot point or box centre, per zone) is tested against every zone polygon at once; the raw
answer must hold for ``min_inside_s`` seconds before the track's confirmed state flips (entering *and*
leaving), so a person walking along a zone's edge does not produce a burst of enter/leave events. "Hold for
``min_inside_s``": the time from the first frame of the streak (the first sighting that disagrees with the
confirmed state) to the current one is at least ``min_inside_s`` (to a microsecond), and every sighting of
the track between disagreed too (frames the track is not seen in neither break nor extend the streak's
count; its time runs on). Times are the engine's frame times (the tracker's ``frame index / fps``), so one
value serves any frame rate: 0.25 s is 3 frames at 7 fps (the span of frames 0, 1, 2 is 2/7 s) and 9 at
30 fps; 0 flips on the first disagreeing frame. The visit starts at the first frame of the inside streak and
ends at the first frame of the outside streak (or the last frame seen, for a track that ends inside).

State is kept per (track row, zone) in arrays owned by :class:`ZoneRules`; rows follow the engine's track
table (:meth:`add_rows`, :meth:`keep_rows`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from campus_shared.config import Zone
from campus_shared.geometry import pack_polygons, points_in_polygons

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Slack of the "held for at least ``min_inside_s``" test, seconds (frame times are ``index / fps``, rounded).
TIME_TOLERANCE_S = 1e-6


@dataclass(frozen=True, slots=True)
class ZoneTransition:
    """A confirmed change of one track's state for one zone."""

    row: int
    zone_index: int
    entered: bool
    #: For a leave: time from the visit's start to its end, seconds.
    dwell_s: float | None


class ZoneRules:
    """Vectorised zone membership for the Z zones of one camera.

    Args:
        zones: the camera's zones (polygons in normalised image points).
    """

    def __init__(self, zones: Sequence[Zone]) -> None:
        self.zones = tuple(zones)
        self.names = tuple(z.name for z in self.zones)
        self.count = len(self.zones)
        self._packed = pack_polygons([z.polygon for z in self.zones])
        self._foot_cols = np.array([z.anchor == "foot" for z in self.zones], dtype=np.bool_)
        self._any_center = not bool(np.all(self._foot_cols))
        self._min_s = np.array([z.min_inside_s for z in self.zones], dtype=np.float64) - TIME_TOLERANCE_S
        z = self.count
        self.inside: BoolArray = np.zeros((0, z), dtype=np.bool_)
        self._streak: IntArray = np.zeros((0, z), dtype=np.int64)
        self._streak_t: FloatArray = np.zeros((0, z))
        self._enter_t: FloatArray = np.zeros((0, z))
        self._last_seen_t: FloatArray = np.zeros(0)

    def add_rows(self, n: int) -> None:
        """Append ``n`` fresh tracks (outside every zone)."""
        z = self.count
        self.inside = np.concatenate([self.inside, np.zeros((n, z), dtype=np.bool_)])
        self._streak = np.concatenate([self._streak, np.zeros((n, z), dtype=np.int64)])
        self._streak_t = np.concatenate([self._streak_t, np.zeros((n, z))])
        self._enter_t = np.concatenate([self._enter_t, np.zeros((n, z))])
        self._last_seen_t = np.concatenate([self._last_seen_t, np.zeros(n)])

    def keep_rows(self, keep: BoolArray) -> None:
        """Drop the rows where ``keep`` is False."""
        self.inside = self.inside[keep]
        self._streak = self._streak[keep]
        self._streak_t = self._streak_t[keep]
        self._enter_t = self._enter_t[keep]
        self._last_seen_t = self._last_seen_t[keep]

    def raw_inside(self, foot_norm: FloatArray, center_norm: FloatArray) -> BoolArray:
        """``(K, Z)`` whether each anchor is inside each zone polygon (before hysteresis)."""
        in_foot = points_in_polygons(foot_norm, self._packed)
        if not self._any_center:
            return in_foot
        in_center = points_in_polygons(center_norm, self._packed)
        return np.where(self._foot_cols[None, :], in_foot, in_center)

    def update(self, rows: IntArray, raw: BoolArray, t_s: float) -> list[ZoneTransition]:
        """Feed one frame's raw membership ``(K, Z)`` of the tracks at ``rows`` (K,); returns the flips."""
        if rows.shape[0] == 0 or self.count == 0:
            self._last_seen_t[rows] = t_s
            return []
        inside = self.inside[rows]
        streak = self._streak[rows]
        disagree = raw != inside
        new_streak = np.where(disagree, streak + 1, 0)
        streak_t = np.where(disagree & (streak == 0), t_s, self._streak_t[rows])
        flip = disagree & (t_s - streak_t >= self._min_s[None, :])
        out: list[ZoneTransition] = []
        if np.any(flip):
            enter_t = self._enter_t[rows]
            for k, j in zip(*np.nonzero(flip), strict=True):
                row = int(rows[k])
                if raw[k, j]:
                    enter_t[k, j] = streak_t[k, j]
                    out.append(ZoneTransition(row, int(j), entered=True, dwell_s=None))
                else:
                    dwell = float(streak_t[k, j] - enter_t[k, j])
                    out.append(ZoneTransition(row, int(j), entered=False, dwell_s=dwell))
            self._enter_t[rows] = enter_t
            inside = inside ^ flip
            new_streak = np.where(flip, 0, new_streak)
        self.inside[rows] = inside
        self._streak[rows] = new_streak
        self._streak_t[rows] = streak_t
        self._last_seen_t[rows] = t_s
        return out

    def last_seen_times(self) -> FloatArray:
        """``(T,)`` time each track row was last fed, seconds (read-only view)."""
        view = self._last_seen_t.view()
        view.setflags(write=False)
        return view

    def visit_start(self, row: int, zone_index: int) -> float:
        """When the current visit of the track at ``row`` to a zone started, seconds."""
        return float(self._enter_t[row, zone_index])

    def move_row(self, old_row: int, new_row: int) -> None:
        """Give ``new_row`` the zone state of ``old_row`` (visits continue), and clear ``old_row``."""
        for a in (self.inside, self._streak, self._streak_t, self._enter_t):
            a[new_row] = a[old_row]
        self.inside[old_row] = False
        self._streak[old_row] = 0

    def close_rows(self, rows: Sequence[int]) -> list[ZoneTransition]:
        """Tracks that ended: a leave for every zone they were inside, dwell up to their last frame seen."""
        out: list[ZoneTransition] = []
        for row in rows:
            for j in np.flatnonzero(self.inside[row]):
                dwell = float(self._last_seen_t[row] - self._enter_t[row, j])
                out.append(ZoneTransition(int(row), int(j), entered=False, dwell_s=dwell))
            self.inside[row] = False
        return out
