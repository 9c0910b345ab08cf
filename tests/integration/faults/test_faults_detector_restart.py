"""A detector restarted mid-stream against a tracker that keeps running (real broker, real processes).

The restarted detector numbers its frames from 0 again, under a new ``run_id``. The tracker must track the
new run from its first frame (not drop it as stale until the frame numbers pass the previous run's), log the
restart and count it on its status (``<camera>.detector_restarts``).
"""

from __future__ import annotations

import asyncio
import contextlib
import uuid

import pytest
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.paths import default_data_dir
from campus_shared.schemas.v1 import DetectionsMessage, TracksMessage
from campus_shared.topics import TopicTree

from tests.integration.faults import feeds
from tests.integration.faults.procs import START_S, Processes, observing, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CAMERA = "cam1"
#: PETS09-S2L1: people in view from the first frame, 795 frames (the run is cut long before the end).
CLIP = default_data_dir() / "pets09_s2l1" / "vtest.avi"
#: Frames the tracker tracks from the first run before the detector is killed.
FIRST_RUN_FRAMES = 30


async def _collect(
    broker: Mosquitto, root: str, detections: list[DetectionsMessage], tracks: list[TracksMessage]
) -> None:
    bus = MqttBus(MqttSettings(port=broker.port, topic_root=root, client_id=f"t-{uuid.uuid4().hex[:8]}"))
    topics = TopicTree(root)
    det_sub = bus.subscribe(topics.detections(CAMERA))
    trk_sub = bus.subscribe(topics.tracks(CAMERA))

    async def pump_detections() -> None:
        while True:
            detections.append((await det_sub.get()).message)

    async def pump_tracks() -> None:
        while True:
            tracks.append((await trk_sub.get()).message)

    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(bus.run())
            tg.create_task(pump_detections())
            tg.create_task(pump_tracks())
    finally:
        await bus.close()


async def test_restarted_detector_is_tracked_from_its_first_frame(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes
) -> None:
    assert CLIP.is_file(), f"the PETS09 clip is missing: looked for {CLIP}"
    det_instance = f"det-{uuid.uuid4().hex[:6]}"
    trk_instance = f"trk-{uuid.uuid4().hex[:6]}"
    detections: list[DetectionsMessage] = []
    tracks: list[TracksMessage] = []
    collector = asyncio.create_task(_collect(mosquitto, topic_prefix, detections, tracks))
    det_env = service_env(
        "detector",
        port=mosquitto.port,
        topic_root=topic_prefix,
        instance=det_instance,
        CAMERA_ID=CAMERA,
        SOURCE=str(CLIP),
        INTRA_OP_THREADS="1",
    )
    trk_env = service_env(
        "tracker", port=mosquitto.port, topic_root=topic_prefix, instance=trk_instance, CAMERAS=CAMERA
    )
    try:
        async with observing(mosquitto.port, topic_prefix) as obs:
            await obs.bus.publish(obs.topics.config(CAMERA), feeds.config(CAMERA, 1))
            tracker = processes.start("tracker", trk_env, trk_instance)
            await obs.until(
                lambda s: s.state("tracker", trk_instance) == "online",
                START_S,
                f"the tracker comes online\n{tracker.log_tail()}",
            )
            detector = processes.start("detector", det_env, det_instance)
            await obs.until(
                lambda s: (s.stat("tracker", trk_instance, f"{CAMERA}.frames") or 0) >= FIRST_RUN_FRAMES,
                START_S,
                f"the tracker tracks the first run\n{processes.logs()}",
            )
            detector.kill()  # a crash: no drain, the next run numbers its frames from 0 again
            first_run = {m.run_id for m in detections}
            assert len(first_run) == 1, first_run
            last_index = max(m.frame_index for m in detections)
            assert last_index >= FIRST_RUN_FRAMES - 1, "the first run went past the second run's start"
            detector.start()

            def second_run() -> list[DetectionsMessage]:
                return [m for m in detections if m.run_id not in first_run]

            await obs.until(
                lambda s: len(second_run()) >= 5,
                START_S,
                f"the restarted detector publishes a new run\n{detector.log_tail()}",
            )
            first_new = second_run()[0]
            assert first_new.run_id is not None
            assert first_new.frame_index < last_index, "the new run numbers its frames from the start"
            await obs.until(
                lambda s: any(t.captured_at == first_new.captured_at for t in tracks),
                START_S,
                f"the new run's first frame is tracked\n{tracker.log_tail()}",
            )
            status = await obs.ping("tracker", trk_instance)
    finally:
        collector.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await collector
    tracked = next(t for t in tracks if t.captured_at == first_new.captured_at)
    assert tracked.frame_index == first_new.frame_index, "tracks carry the detector's frame number"
    assert status.stats[f"{CAMERA}.stale_frames"] == 0, status.stats
    assert status.stats[f"{CAMERA}.detector_restarts"] == 1, status.stats
    assert "the detector restarted" in tracker.log_tail(200), tracker.log_tail()
    assert tracker.alive, tracker.log_tail()
