"""In-memory live state of one API process: each camera's last occupancy message and last tracks frame
(people positions are live and short-lived: never written anywhere), snapshots held for a short time
(never written anywhere), and the requests waiting for a snapshot."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass

from campus_shared.schemas.v1 import OccupancyMessage, SnapshotMessage, TracksMessage

from campus_config_api.core.live_map import HeldFrame, newer_frame, stale_cameras
from campus_config_api.core.status import newest

Clock = Callable[[], float]


@dataclass(frozen=True, slots=True)
class HeldSnapshot:
    camera_id: str
    message: SnapshotMessage
    jpeg: bytes
    expires_at: float


class LiveState:
    """Occupancy and tracks cache, snapshot hold. ``clock`` is a monotonic clock in seconds; a camera's
    tracks frame is forgotten ``people_stale_s`` after it arrived unless a newer one came."""

    def __init__(self, *, snapshot_ttl_s: float, clock: Clock, people_stale_s: float = 5.0) -> None:
        self.snapshot_ttl_s = snapshot_ttl_s
        self.people_stale_s = people_stale_s
        self._clock = clock
        self._occupancy: dict[str, OccupancyMessage] = {}
        self._frames: dict[str, HeldFrame] = {}
        self._snapshots: dict[str, HeldSnapshot] = {}
        self._waiters: dict[str, tuple[str, asyncio.Future[HeldSnapshot]]] = {}
        #: replies naming a pending request but coming from another camera (dropped)
        self.foreign_snapshots = 0

    # -- occupancy -------------------------------------------------------------------------------------
    def put_occupancy(self, message: OccupancyMessage) -> None:
        if message.camera_id is None:
            return
        current = self._occupancy.get(message.camera_id)
        candidates = [message] if current is None else [current, message]
        self._occupancy[message.camera_id] = newest(candidates)[message.camera_id]

    def occupancy(self) -> dict[str, OccupancyMessage]:
        return dict(self._occupancy)

    def forget_camera(self, camera_id: str) -> None:
        self._occupancy.pop(camera_id, None)
        self._frames.pop(camera_id, None)

    # -- tracks (people positions) ---------------------------------------------------------------------
    def put_tracks(self, camera_id: str, message: TracksMessage) -> None:
        """Keep ``message`` as the camera's latest frame (an older capture arriving late is ignored)."""
        held = HeldFrame(message, self._clock())
        for cam in stale_cameras(self._frames, now_s=held.received_s, stale_s=self.people_stale_s):
            del self._frames[cam]
        self._frames[camera_id] = newer_frame(self._frames.get(camera_id), held)

    def frames(self) -> tuple[dict[str, HeldFrame], float]:
        """The latest frame per camera with stale ones dropped, and the clock reading they were judged at."""
        now = self._clock()
        for cam in stale_cameras(self._frames, now_s=now, stale_s=self.people_stale_s):
            del self._frames[cam]
        return dict(self._frames), now

    # -- snapshots -------------------------------------------------------------------------------------
    def expect_snapshot(self, request_id: str, camera_id: str) -> asyncio.Future[HeldSnapshot]:
        """A future for the snapshot of ``camera_id`` answering ``request_id``."""
        future: asyncio.Future[HeldSnapshot] = asyncio.get_running_loop().create_future()
        self._waiters[request_id] = (camera_id, future)
        return future

    def cancel_wait(self, request_id: str) -> None:
        waiter = self._waiters.pop(request_id, None)
        if waiter is not None and not waiter[1].done():
            waiter[1].cancel()

    def put_snapshot(self, camera_id: str, message: SnapshotMessage, jpeg: bytes) -> bool:
        """Hold a snapshot that was asked for, from the camera it was asked of (``camera_id`` is the
        camera of the topic it came on, which the broker's ACL vouches for); False (and dropped) when nobody
        asked for it or another camera answers: the request stays open for the right one."""
        waiter = self._waiters.get(message.request_id)
        if waiter is None or waiter[0] != camera_id:
            self.foreign_snapshots += waiter is not None
            return False
        del self._waiters[message.request_id]
        future = waiter[1]
        held = HeldSnapshot(camera_id, message, jpeg, self._clock() + self.snapshot_ttl_s)
        self._expire()
        self._snapshots[message.request_id] = held
        if not future.done():
            future.set_result(held)
        return True

    def snapshot(self, request_id: str) -> HeldSnapshot | None:
        self._expire()
        return self._snapshots.get(request_id)

    def _expire(self) -> None:
        now = self._clock()
        for rid in [rid for rid, held in self._snapshots.items() if held.expires_at <= now]:
            del self._snapshots[rid]
