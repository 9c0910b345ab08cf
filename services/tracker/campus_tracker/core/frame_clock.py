"""A camera's frame order and scene clock across detector runs (pure: time comes in with the frames).

A detector numbers its frames from 0 each time it (re)opens its source: after a crash, a reboot or a new
source in its config. Each such run carries its own ``run_id`` (``DetectionsMessage.run_id``). The tracker
orders frames *within* a run by ``frame_index`` (an older or repeated one is stale and skipped) and starts
a new frame order when a new run begins, so a restarted detector is tracked from its first frame instead of
being dropped until its frame numbers pass the previous run's.

The scene clock (dwell times, line hysteresis, speeds, travel times between cameras) runs on frames:
``t_s`` advances by ``1 / frame_rate_hz`` per frame of a run. It never goes back: a new run continues from
the last frame's time plus the capture-time gap between the two runs' frames (at least one frame period),
and a change of frame rate within a run continues from the last frame's time at the new rate. The
tracker's own frame number (``frame``, given to the scene rules, which need it increasing) likewise
continues across runs.
"""

from __future__ import annotations

import datetime as dt
from collections import deque
from dataclasses import dataclass

#: Runs remembered after they were superseded: a late frame of one of them is stale, not a new run.
RETIRED_RUNS_KEPT = 8


@dataclass(frozen=True, slots=True)
class FrameTime:
    """Where one accepted frame sits on the camera's clock.

    Attributes:
        frame: the tracker's frame number (increasing across detector runs; equals the detector's
            ``frame_index`` until the first restart).
        t_s: scene time, seconds (not decreasing; ``frame_index / frame_rate_hz`` until the first restart or
            change of frame rate).
        new_run: this frame starts a detector run after frames of another one (a restart).
        previous_run: the run it replaced (when ``new_run``).
        previous_frame_index: the replaced run's last ``frame_index`` (when ``new_run``).
    """

    frame: int
    t_s: float
    new_run: bool = False
    previous_run: str | None = None
    previous_frame_index: int | None = None


class FrameClock:
    """Orders one camera's frames and keeps its scene clock; feed every frame to :meth:`advance`.

    Counters: ``stale_frames`` (frames refused: not newer than one already seen in their run, or of a run
    already superseded) and ``restarts`` (new runs after the first).
    """

    def __init__(self) -> None:
        self.run_id: str | None = None
        self.stale_frames = 0
        self.restarts = 0
        self._retired: deque[str | None] = deque(maxlen=RETIRED_RUNS_KEPT)
        self._last_index: int | None = None
        self._last_t = 0.0
        self._last_at: dt.datetime | None = None
        self._frame_offset = 0
        # the clock's anchor: t_s = anchor_t + (frame_index - anchor_index) / anchor_fps
        self._anchor_index = 0
        self._anchor_t = 0.0
        self._anchor_fps = 0.0

    @property
    def last_frame_index(self) -> int | None:
        """The current run's last accepted ``frame_index`` (None before the first frame)."""
        return self._last_index

    def advance(
        self, frame_index: int, run_id: str | None, captured_at: dt.datetime, frame_rate_hz: float
    ) -> FrameTime | None:
        """Accept a frame and place it on the clock, or return None for a stale one (counted).

        Args:
            frame_index: the detector's frame number within its run.
            run_id: the detector run (None from a detector that does not send one: one endless run).
            captured_at: the frame's capture time (only the gap between two runs is taken from it).
            frame_rate_hz: the stream's frame rate now (> 0).
        """
        last = self._last_index
        new_run = last is not None and run_id != self.run_id
        if new_run and run_id in self._retired:
            self.stale_frames += 1
            return None
        if last is not None and not new_run and frame_index <= last:
            self.stale_frames += 1
            return None
        previous_run = self.run_id
        if last is None:
            self.run_id = run_id
            self._anchor_fps = frame_rate_hz
        elif new_run:
            self._retired.append(self.run_id)
            self.restarts += 1
            self.run_id = run_id
            period_s = 1.0 / frame_rate_hz
            gap_s = period_s if self._last_at is None else (captured_at - self._last_at).total_seconds()
            self._frame_offset = last + self._frame_offset + 1 - frame_index
            self._anchor_index, self._anchor_t = frame_index, self._last_t + max(period_s, gap_s)
            self._anchor_fps = frame_rate_hz
        elif frame_rate_hz != self._anchor_fps:
            # a new rate continues from the last frame's time
            self._anchor_index, self._anchor_t, self._anchor_fps = last, self._last_t, frame_rate_hz
        t_s = self._anchor_t + (frame_index - self._anchor_index) / self._anchor_fps
        self._last_index, self._last_t, self._last_at = frame_index, t_s, captured_at
        frame = frame_index + self._frame_offset
        if new_run:
            return FrameTime(frame, t_s, True, previous_run, last)
        return FrameTime(frame, t_s)
