"""The broker restarted mid-stream: tracker and reid (processes) reconnect by themselves; no event, handoff or
config change is lost; QoS 0 detections published while the broker is away are counted as dropped.

End-to-end counts: the tracker numbers its events (``seq`` 1, 2, 3, ... per process), so a lost event is a
gap in the sequence the test receives; every entry handoff the test publishes must come back as exactly one
identity; the config revision published while the broker is down must be the one the tracker runs.
"""

from __future__ import annotations

import asyncio
import contextlib
import uuid
from collections.abc import Callable

import pytest
from campus_shared.mqtt import MqttBus, MqttSettings

from tests.integration.faults import feeds
from tests.integration.faults.procs import START_S, Processes, observing, online_since, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CAMERA = "cam1"
#: Frames streamed before, during and after the restart (at ``feeds.FPS``).
FRAMES_BEFORE, FRAMES_AFTER = 60, 60
#: Handoff pairs sent before and after the restart (one pair per ``PAIR_EVERY_FRAMES`` frames).
PAIR_EVERY_FRAMES = 10
#: Empty frames at the end, so every open track ends (the tracker is frame-driven).
FLUSH_FRAMES = 80


def contiguous(seqs: list[int]) -> bool:
    """True for 1, 2, ..., n (no gap, no duplicate)."""
    return bool(seqs) and seqs == list(range(1, len(seqs) + 1))


async def test_broker_restart_loses_no_event_handoff_or_config(
    start_server: Callable[[Mosquitto], Mosquitto],
    redis_db_url: str,
    topic_prefix: str,
    processes: Processes,
) -> None:
    broker = start_server(Mosquitto())
    run = uuid.uuid4().hex[:6]
    tracker = processes.start(
        "tracker",
        service_env(
            "tracker",
            port=broker.port,
            topic_root=topic_prefix,
            instance=f"trk-{run}",
            CAMERAS=CAMERA,
            MQTT__PUBLISH_TIMEOUT_S="30",
        ),
        f"trk-{run}",
    )
    reid = processes.start(
        "reid",
        service_env(
            "reid",
            port=broker.port,
            topic_root=topic_prefix,
            instance=f"reid-{run}",
            REDIS_URL=redis_db_url,
            REDIS_PREFIX=f"t{run}",
            SHARE_GROUP=f"g{run}",
            # a persistent session: handoffs that arrive while the broker is back but the reid has not yet
            # resubscribed are kept for it (see docs/SECURITY.md and the report: production needs the same)
            MQTT__CLIENT_ID=f"reid-{run}",
            MQTT__SESSION_EXPIRY_S="600",
        ),
        f"reid-{run}",
    )
    sender = MqttBus(
        MqttSettings(
            port=broker.port,
            topic_root=topic_prefix,
            client_id=f"sender-{run}",
            session_expiry_s=300,
            reconnect_min_s=0.1,
            reconnect_max_s=0.5,
            publish_timeout_s=30.0,
        )
    )
    sender_task = asyncio.create_task(sender.run())
    try:
        async with observing(broker.port, topic_prefix) as obs:
            await sender.wait_connected(START_S)
            t = obs.topics
            await sender.publish(t.config(CAMERA), feeds.config(CAMERA, 1))
            await obs.until(
                lambda s: (
                    online_since(s, "tracker", tracker.instance, None)
                    and online_since(s, "reid", reid.instance, None)
                    and (s.status("tracker", tracker.instance) or _NO).config_revisions.get(CAMERA) == 1
                ),
                START_S,
                f"tracker and reid online, tracker on revision 1\n{processes.logs()}",
            )
            frame = 0
            pairs = 0

            async def stream(frames: int) -> None:
                nonlocal frame, pairs
                for _ in range(frames):
                    await sender.publish(t.detections(CAMERA), feeds.detections(CAMERA, frame))
                    if frame % PAIR_EVERY_FRAMES == 0:
                        await sender.publish(t.handoffs("west"), feeds.handoff("exit", pairs))
                        await sender.publish(t.handoffs("east"), feeds.handoff("entry", pairs))
                        pairs += 1
                    frame += 1
                    await asyncio.sleep(1.0 / feeds.FPS)  # a camera's pace

            await stream(FRAMES_BEFORE)
            # the restart: SIGTERM (Mosquitto saves its persistent sessions), then start on the same port;
            # meanwhile a new config revision and QoS 0 frames are published (the frames are dropped)
            await asyncio.to_thread(broker.stop_process)
            config_sent = asyncio.create_task(sender.publish(t.config(CAMERA), feeds.config(CAMERA, 2)))
            for _ in range(10):
                await sender.publish(t.detections(CAMERA), feeds.detections(CAMERA, frame))
                frame += 1
            await asyncio.sleep(1.0)  # the scenario: the broker stays away for a while
            await asyncio.to_thread(broker.start)
            await config_sent
            await stream(FRAMES_AFTER)
            empty_from = frame
            for _ in range(FLUSH_FRAMES):
                await sender.publish(
                    t.detections(CAMERA),
                    feeds.detections(CAMERA, frame).model_copy(update={"detections": ()}),
                )
                frame += 1
                await asyncio.sleep(1.0 / feeds.FPS)  # a camera's pace
            producer = f"tracker/{tracker.instance}"
            await obs.until(
                lambda s: len(s.identities) >= pairs,
                30.0,
                f"an identity for each of the {pairs} entries\n{processes.logs()}",
            )
            await obs.until(
                lambda s: (
                    (s.status("tracker", tracker.instance) or _NO).config_revisions.get(CAMERA) == 2
                    and (s.stat("tracker", tracker.instance, "mqtt_connects") or 0) >= 2
                    and (s.stat("reid", reid.instance, "mqtt_connects") or 0) >= 2
                ),
                30.0,
                f"both services reconnected, tracker on revision 2\n{processes.logs()}",
            )
            # late identities / events, if any were duplicated, are in before the counts
            await obs.settled(("reid", reid.instance))
            tracker_status = await obs.ping("tracker", tracker.instance)
            await obs.settled()
            seqs = obs.seen.reliable_seqs(producer)
            started = {
                e.track_id or 0
                for e in obs.seen.events
                if e.producer == producer and e.type == "track_started"
            }
            ended = {
                e.track_id or 0 for e in obs.seen.events if e.producer == producer and e.type == "track_ended"
            }
            identities = [i for i in obs.seen.identities if i.producer == f"reid/{reid.instance}"]
    finally:
        await sender.close()
        sender_task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await sender_task
    assert tracker.alive, tracker.log_tail()
    assert reid.alive, reid.log_tail()
    # no reliable event lost: the tracker's event numbers arrive without a gap, every started track ended
    assert contiguous(seqs), f"event seqs with gaps: {seqs}"
    assert started, "the feed starts tracks"
    assert started == ended, f"started {sorted(started)} vs ended {sorted(ended)}"
    # every entry got exactly one identity; no handoff was published to nobody (after the restart the broker
    # answers "no matching subscribers" until the reid has resubscribed its $share filter: the bus resends)
    assert sender.stats.publish_unrouted == 0
    assert sorted(i.track_id for i in identities) == list(range(pairs))
    assert all(i.matched for i in identities), [i.track_id for i in identities if not i.matched]
    # QoS 0 frames published while the broker was away were dropped and counted (by the sender's bus);
    # the tracker processed no more frames than reached the broker
    assert sender.stats.publish_dropped >= 10
    frames_done = tracker_status.stats[f"{CAMERA}.frames"]
    assert frames_done <= empty_from + FLUSH_FRAMES - sender.stats.publish_dropped
    assert frames_done > FRAMES_BEFORE // 2, "frames flowed before and after the restart"


class _NoStatus:
    """Stands in for a status not seen yet (``config_revisions`` empty)."""

    config_revisions: dict[str, int] = {}  # noqa: RUF012 - read-only stand-in


_NO = _NoStatus()
