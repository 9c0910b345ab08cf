"""Which person boxes get an appearance embedding this frame (pure; the caller gives the frame's time).

Time is the frame's *media time* in seconds, ``frame.index / fps`` (the source's nominal rate; a live
source's index counts the frames it dropped, so its media time keeps pace with the camera): the detector
service and the offline pipeline both know it (source fps / seqinfo or container rate) and so pick the same
boxes, and one setting serves any frame rate (0.7 s is every 5th frame at 7 fps and every 21st at 30 fps).

Embedding every box of every frame costs about 3 ms of CPU per crop here (OSNet x0_25, one thread; bench 31),
and PETS09 has 7-8 people a frame, so the detector embeds on a budget (on PETS09 with one handoff line,
about 1.6 near-line and 1.2 other boxes a frame; 20 frames between samples at 7 fps (``embed_every_s``
2.9 s) instead of 5 (0.7 s) measured 22 % fewer crops at the same MOTA / IDF1 there, not shipped: the
split-view handoffs were not re-measured):

- the frame is cut into square *regions* (``cell_norm`` of the frame's width / height); a box is due when
  its centre's region was last embedded at least ``every_s`` seconds ago (the detector has no track ids; a
  person walking through regions is sampled as they go, a person standing still every ``every_s``);
- boxes whose foot point is within ``near_line_dist_norm`` of a handoff line are due every
  ``near_line_every_s`` (handoffs need samples right where people leave and enter; 0.14 s: every frame at
  7 fps, every 5th at 30 fps);
- boxes touching the frame's border (within ``border_norm``) are skipped: a person half out of view gives
  a crop of half a person, and its embedding drags handoff galleries toward "anyone at the edge";
- boxes covered by another box over more than ``max_covered`` of their area are skipped: the crop would mix
  two people (PETS pairs walking side by side), and one mixed sample can make a gallery match the wrong one;
- at most ``max_per_frame`` boxes a frame: near-line boxes first, then the longest-waiting regions, then
  the larger boxes (bigger crops give better embeddings).

"At least ``every_s`` ago" allows a microsecond (``TIME_TOLERANCE_S``) for the rounding of ``index / fps``.
When time goes back (a file source played again numbers its frames from 0), the budget starts afresh.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from campus_detector.core.errors import DetectorError

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.intp]

#: Period of boxes near a handoff line, seconds: every frame up to 7 fps (1/7 s = 0.143 s), the rate the
#: budget was measured at (bench 31); a constant, not a camera setting (nothing has needed another value).
NEAR_LINE_EVERY_S = 0.14
#: Slack of the "waited at least the period" test, seconds (``index / fps`` rounds).
TIME_TOLERANCE_S = 1e-6
#: A region never embedded "waited" this long (any period is shorter).
_NEVER_S = -1e18


@dataclass(frozen=True, slots=True)
class EmbedBudgetConfig:
    """Settings of :class:`EmbedBudget` (times are seconds of media time; lengths are normalised).

    Attributes:
        every_s: a region is embedded at most every this many seconds (higher: cheaper, staler appearance;
            0: every frame).
        near_line_every_s: the same for boxes near a handoff line.
        near_line_dist_norm: "near" a line: foot point distance to the segment, in frame-normalised units.
        max_per_frame: hard cap of crops per frame (0 turns embedding off).
        cell_norm: region size as a fraction of the frame's width and height.
        border_norm: boxes closer than this to the frame's left or right border are never embedded.
        max_covered: boxes with more than this fraction of their area inside another box are not embedded.
    """

    every_s: float = 0.7
    near_line_every_s: float = NEAR_LINE_EVERY_S
    near_line_dist_norm: float = 0.15
    max_per_frame: int = 8
    cell_norm: float = 0.05
    border_norm: float = 0.005
    max_covered: float = 0.25

    def __post_init__(self) -> None:
        if not (self.every_s >= 0.0 and self.near_line_every_s >= 0.0):  # NaN fails too
            raise DetectorError(
                f"embedding periods must be >= 0 s, got {self.every_s} and {self.near_line_every_s}"
            )
        if self.max_per_frame < 0 or not 0.0 < self.cell_norm <= 1.0 or self.near_line_dist_norm < 0.0:
            raise DetectorError("max_per_frame >= 0, cell_norm in (0, 1] and near_line_dist_norm >= 0")


def _segment_distance(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    d = end - start
    t = np.clip(((points - start) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    closest = start + t[:, None] * d[None, :]
    dist: FloatArray = np.linalg.norm(points - closest, axis=1)
    return dist


def _covered_fraction(boxes: FloatArray) -> FloatArray:
    """``(N,)`` the largest fraction of each box's area that lies inside one other box."""
    n = boxes.shape[0]
    if n < 2:
        return np.zeros(n)
    x1 = np.maximum(boxes[:, None, 0], boxes[None, :, 0])
    y1 = np.maximum(boxes[:, None, 1], boxes[None, :, 1])
    x2 = np.minimum(boxes[:, None, 2], boxes[None, :, 2])
    y2 = np.minimum(boxes[:, None, 3], boxes[None, :, 3])
    inter = np.clip(x2 - x1, 0.0, None) * np.clip(y2 - y1, 0.0, None)
    np.fill_diagonal(inter, 0.0)
    area = np.maximum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1e-12)
    frac: FloatArray = inter.max(axis=1) / area
    return frac


class EmbedBudget:
    """Per-camera embedding budget state.

    Args:
        config: periods, cap and region size.
        handoff_lines: ``((x1, y1), (x2, y2))`` normalised segments of the camera's handoff lines.
    """

    def __init__(
        self,
        config: EmbedBudgetConfig | None = None,
        handoff_lines: Sequence[tuple[tuple[float, float], tuple[float, float]]] = (),
    ) -> None:
        self.config = config or EmbedBudgetConfig()
        self._lines = [
            (np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)) for a, b in handoff_lines
        ]
        self._last: dict[tuple[int, int], float] = {}
        self._latest_t: float | None = None

    def select(self, t_s: float, boxes_xyxy_norm: npt.ArrayLike) -> IndexArray:
        """Rows of ``boxes_xyxy_norm`` ``(N, 4)`` (normalised ``x1, y1, x2, y2``) to embed this frame.

        ``t_s``: the frame's media time, seconds (``frame.index / fps``). Records the chosen rows' regions as
        embedded at ``t_s``; a ``t_s`` before the previous frame's starts the budget afresh (a new run).
        """
        cfg = self.config
        if self._latest_t is not None and t_s < self._latest_t:
            self._last.clear()
        self._latest_t = t_s
        boxes = np.asarray(boxes_xyxy_norm, dtype=np.float64).reshape(-1, 4)
        n = boxes.shape[0]
        if n == 0 or cfg.max_per_frame == 0:
            return np.zeros(0, dtype=np.intp)
        centre = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)
        foot = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]], axis=1)
        near = np.zeros(n, dtype=np.bool_)
        for a, b in self._lines:
            near |= _segment_distance(foot, a, b) <= cfg.near_line_dist_norm
        cells = [
            (int(cx // cfg.cell_norm), int(cy // cfg.cell_norm))
            for cx, cy in np.clip(centre, 0.0, 1.0 - 1e-9)
        ]
        waited = np.array([t_s - self._last.get(c, _NEVER_S) for c in cells], dtype=np.float64)
        period = np.where(near, cfg.near_line_every_s, cfg.every_s)
        inside = (boxes[:, 0] > cfg.border_norm) & (boxes[:, 2] < 1.0 - cfg.border_norm)
        clear = _covered_fraction(boxes) <= cfg.max_covered
        due = np.flatnonzero((waited >= period - TIME_TOLERANCE_S) & inside & clear)
        if due.shape[0] == 0:
            return np.zeros(0, dtype=np.intp)
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        # lexsort: last key is primary -> near first, then longest wait, then larger area.
        order = np.lexsort((-area[due], -np.minimum(waited[due], 1e6), ~near[due]))
        chosen = np.sort(due[order][: cfg.max_per_frame]).astype(np.intp)
        for i in chosen:
            self._last[cells[int(i)]] = t_s
        return chosen
