"""Scene events (QoS 1) and retained occupancy over a real Mosquitto, built by ``core.scene.wire``."""

from __future__ import annotations

import asyncio
import datetime as dt

import pytest
from campus_shared.config import CameraConfig, Line, Zone
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.schemas.v1 import EventMessage
from campus_shared.topics import ANY, TopicTree
from campus_tracker.core.scene import SceneEngine, SceneTrack
from campus_tracker.core.scene.wire import event_message, occupancy_message

from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration
T0 = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
CAMERA = "cam1"


def person(tid: int, x: float, y: float) -> SceneTrack:
    return SceneTrack(tid, 0, (x * 100 - 3, y * 100 - 10, x * 100 + 3, y * 100), 0.9)


async def test_events_and_retained_occupancy_reach_subscribers(
    mosquitto: Mosquitto, topic_prefix: str
) -> None:
    cfg = CameraConfig(
        camera_id=CAMERA,
        name="c",
        lines=(Line(name="gate", start=(0.5, 0.0), end=(0.5, 1.0), handoff=True),),
        zones=(
            Zone(name="plaza", polygon=[(0.6, 0.2), (0.9, 0.2), (0.9, 0.8), (0.6, 0.8)], min_inside_s=0.1),
        ),
    )
    engine = SceneEngine(cfg, (100, 100), 10.0)
    topics = TopicTree(topic_prefix)
    settings = MqttSettings(port=mosquitto.port, topic_root=topic_prefix, reconnect_min_s=0.1)
    pub, sub = MqttBus(settings), MqttBus(settings)
    events = sub.subscribe(topics.events(ANY))
    tasks = [asyncio.create_task(b.run()) for b in (pub, sub)]
    sent: list[EventMessage] = []
    try:
        await pub.wait_connected(10)
        await sub.wait_connected(10)
        seq = 0
        for f in range(1, 12):
            at = T0 + dt.timedelta(seconds=f / 10)
            step = engine.step(f, f / 10, [person(1, 0.3 + 0.05 * f, 0.5)])
            for ev in step.events:
                seq += 1
                env = {"camera_id": CAMERA, "seq": seq, "captured_at": at, "producer": "tracker/test"}
                msg = event_message(ev, env, {1: "g-1"})
                sent.append(msg)
                await pub.publish(topics.events(CAMERA), msg)
            if step.occupancy is not None:
                seq += 1
                env = {"camera_id": CAMERA, "seq": seq, "captured_at": at, "producer": "tracker/test"}
                await pub.publish(
                    topics.occupancy(CAMERA), occupancy_message(step.occupancy, env, people_in_view=1)
                )
        assert [m.type for m in sent] == ["line_crossed", "zone_entered"]
        got = [(await asyncio.wait_for(events.get(), 10)).message for _ in sent]
        assert [(m.type, m.line, m.direction, m.zone, m.global_id) for m in got] == [
            ("line_crossed", "gate", "out", None, "g-1"),
            ("zone_entered", None, None, "plaza", "g-1"),
        ]
        # A subscriber that comes later gets the last occupancy (retained): one person in the plaza.
        late = MqttBus(settings)
        occ = late.subscribe(topics.occupancy(CAMERA))
        late_task = asyncio.create_task(late.run())
        try:
            delivery = await asyncio.wait_for(occ.get(), 10)
            assert delivery.retain
            assert [(z.zone, z.people) for z in delivery.message.zones] == [("plaza", 1)]
        finally:
            await late.close()
            await asyncio.gather(late_task, return_exceptions=True)
    finally:
        for b in (pub, sub):
            await b.close()
        await asyncio.gather(*tasks, return_exceptions=True)
