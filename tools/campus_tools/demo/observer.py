"""What the demo's summary reports: the bus watched as a campus app would, and the summary printed."""

from __future__ import annotations

import asyncio
import dataclasses
import time
from collections import Counter, defaultdict
from typing import Any

from campus_shared.mqtt import MqttBus, Subscription
from campus_shared.topics import ANY, TopicTree

#: Tracks shorter than this (frames) are not counted as people seen (flicker on clutter).
MIN_TRACK_FRAMES = 7
#: The summary observer's queue per subscription (it must not drop the tracks it counts).
OBSERVER_QUEUE = 100_000
#: What each field of the summary means (in the JSON as ``legend``, and printed under the human summary).
LEGEND: dict[str, str] = {
    "frames": "tracks messages the camera's tracker published (one per detector frame; every pass of the "
    "clip when it loops)",
    "fps": "those frames per second of wall time",
    "tracks": "distinct person track ids of the camera's tracker (one per person per appearance; a person "
    "lost and found again gets a new one)",
    "people_seen": f"tracks followed for at least {MIN_TRACK_FRAMES} frames (shorter ones are flicker)",
    "global_ids": "distinct campus-wide ids on those tracks; can exceed tracks: a track starts with its own "
    "global id and takes the other camera's when re-identification matches it, so one track can carry two",
    "crossings": "line crossings counted, per camera, line and direction name",
    "handoffs": "exits and entries the trackers handed to re-identification; identities: its answers; "
    "matched: answers that found the same person in the other camera",
    "events": "tracker events published, by type",
    "crowd_alerts": "crowding events that started (a zone over its crowd threshold)",
    "occupancy_updates": "retained occupancy messages published",
    "clip_wall_s": "seconds the detectors played (all passes)",
    "exit_codes": "each service's exit code (0: clean); the demo exits 1 when one is not 0",
}


@dataclasses.dataclass
class _CamStats:
    frames: int = 0
    first_s: float | None = None
    last_s: float | None = None
    track_frames: Counter[int] = dataclasses.field(default_factory=Counter)
    global_ids: set[str] = dataclasses.field(default_factory=set)


class Observer:
    """Watches the bus like a campus app would and keeps what the summary reports."""

    def __init__(self, bus: MqttBus, topics: TopicTree) -> None:
        self.bus, self.topics = bus, topics
        self.cams: defaultdict[str, _CamStats] = defaultdict(_CamStats)
        self.crossings: Counter[tuple[str, str, str]] = Counter()
        self.events: Counter[str] = Counter()
        self.handoffs: Counter[str] = Counter()
        self.identities = 0
        self.matched = 0
        self.configs: dict[str, int] = {}
        self.last_activity = time.monotonic()
        self.crowd_alerts = 0
        self.occupancy_updates = 0

    async def run(self) -> None:
        t = self.topics
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self._tracks(self.bus.subscribe(t.tracks(ANY))))
            tg.create_task(self._events(self.bus.subscribe(t.events(ANY))))
            tg.create_task(self._handoffs(self.bus.subscribe(t.handoffs(ANY))))
            tg.create_task(self._identity(self.bus.subscribe(t.identity(ANY))))
            tg.create_task(self._configs(self.bus.subscribe(t.config(ANY))))
            tg.create_task(self._occupancy(self.bus.subscribe(t.occupancy(ANY))))

    def _touch(self) -> float:
        self.last_activity = now = time.monotonic()
        return now

    async def _tracks(self, sub: Subscription[Any]) -> None:
        async for d in sub:
            now = self._touch()
            msg = d.message
            cam = self.cams[msg.camera_id]
            cam.frames += 1
            cam.first_s = now if cam.first_s is None else cam.first_s
            cam.last_s = now
            for tr in msg.tracks:
                if tr.class_id != 0:
                    continue
                cam.track_frames[tr.track_id] += 1
                if tr.global_id:
                    cam.global_ids.add(str(tr.global_id))

    async def _events(self, sub: Subscription[Any]) -> None:
        async for d in sub:
            self._touch()
            ev = d.message
            self.events[ev.type] += 1
            if ev.type == "line_crossed" and ev.line and ev.direction:
                self.crossings[(ev.camera_id, ev.line, ev.direction)] += 1
            if ev.type == "crowding" and getattr(ev, "active", None):
                self.crowd_alerts += 1

    async def _handoffs(self, sub: Subscription[Any]) -> None:
        async for d in sub:
            self._touch()
            self.handoffs[str(getattr(d.message, "kind", "handoff"))] += 1

    async def _identity(self, sub: Subscription[Any]) -> None:
        async for d in sub:
            self._touch()
            self.identities += 1
            if getattr(d.message, "matched", False):
                self.matched += 1

    async def _configs(self, sub: Subscription[Any]) -> None:
        async for d in sub:
            self.configs[d.message.config.camera_id] = d.message.config.revision

    async def _occupancy(self, sub: Subscription[Any]) -> None:
        async for _ in sub:
            self.occupancy_updates += 1

    def summary(self) -> dict[str, Any]:
        cams: dict[str, Any] = {}
        for cam_id in sorted(self.cams):
            c = self.cams[cam_id]
            span = (c.last_s - c.first_s) if c.first_s is not None and c.last_s is not None else 0.0
            people = sum(1 for n in c.track_frames.values() if n >= MIN_TRACK_FRAMES)
            cams[cam_id] = {
                "frames": c.frames,
                "people_seen": people,
                "tracks": len(c.track_frames),
                "global_ids": len(c.global_ids),
                "fps": round((c.frames - 1) / span, 2) if span > 0 and c.frames > 1 else 0.0,
            }
        crossings: dict[str, dict[str, dict[str, int]]] = {}
        for (cam, line, direction), n in sorted(self.crossings.items()):
            crossings.setdefault(cam, {}).setdefault(line, {})[direction] = n
        return {
            "cameras": cams,
            "crossings": crossings,
            "handoffs": {
                "published": dict(sorted(self.handoffs.items())),
                "identities": self.identities,
                "matched": self.matched,
            },
            "events": dict(sorted(self.events.items())),
            "crowd_alerts": self.crowd_alerts,
            "occupancy_updates": self.occupancy_updates,
            "legend": LEGEND,
        }


def print_summary(summary: dict[str, Any]) -> None:
    """The human-readable summary (stdout)."""
    print("\nCampusTrack demo summary")
    print(f"  clip              {summary['source']}  ({summary['clip_wall_s']} s)")
    for cam, c in summary["cameras"].items():
        print(
            f"  camera {cam:<10} {c['frames']} frames, {c['fps']} fps, {c['people_seen']} people seen "
            f"({c['tracks']} tracks, {c['global_ids']} global ids)"
        )
    for cam, lines in summary["crossings"].items():
        for line, dirs in lines.items():
            text = ", ".join(f"{d} {n}" for d, n in dirs.items())
            print(f"  crossings         {cam}/{line}: {text}")
    h = summary["handoffs"]
    print(f"  handoffs          {h['published']}; identities {h['identities']}, matched {h['matched']}")
    print(f"  crowd alerts      {summary['crowd_alerts']}")
    if summary.get("ingest"):
        print(f"  ingest            {summary['ingest']['points_written']} points written (embedded InfluxDB)")
    print("  what the numbers mean:")
    for field in ("tracks", "people_seen", "global_ids", "handoffs"):
        print(f"    {field}: {LEGEND[field]}")
