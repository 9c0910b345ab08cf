"""Camera streams that end, drop, stall or send garbage, against ``python -m campus_detector`` processes.

The live camera is an HTTP MJPEG stream (``multipart/x-mixed-replace``) served by the test, which OpenCV's
FFmpeg backend reads like an IP camera's: the test decides when it ends, drops the connection or stalls.
"""

from __future__ import annotations

import asyncio
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.schemas.v1 import DetectionsMessage
from campus_shared.topics import TopicTree

from tests.integration.faults.cameras import FRAME_H, FRAME_W, MjpegCamera, StreamPlan
from tests.integration.faults.procs import START_S, Processes, observing, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CAMERA = "cam1"
#: Seconds after which a stream without frames must be reported on the detector's status (or reopened).
#: OpenCV's own FFmpeg read timeout is 30 s, so only a detector that watches its stream meets this.
STALL_REPORT_S = 10.0


def detector_env(broker: Mosquitto, root: str, instance: str, source: str, **extra: str) -> dict[str, str]:
    return service_env(
        "detector",
        port=broker.port,
        topic_root=root,
        instance=instance,
        CAMERA_ID=CAMERA,
        SOURCE=source,
        INTRA_OP_THREADS="1",
        **extra,
    )


async def _count_detections(broker: Mosquitto, root: str, sink: list[DetectionsMessage]) -> None:
    bus = MqttBus(MqttSettings(port=broker.port, topic_root=root))
    sub = bus.subscribe(TopicTree(root).detections(CAMERA))
    runner = asyncio.create_task(bus.run())
    try:
        while True:
            sink.append((await sub.get()).message)
    finally:
        await bus.close()
        runner.cancel()


async def test_live_stream_that_drops_is_reopened(
    mosquitto: Mosquitto,
    topic_prefix: str,
    processes: Processes,
    camera_factory: Callable[[list[StreamPlan]], MjpegCamera],
) -> None:
    camera = camera_factory([StreamPlan(frames=15)])  # every connection ends after 15 frames
    instance = f"det-{uuid.uuid4().hex[:6]}"
    detector = processes.start(
        "detector", detector_env(mosquitto, topic_prefix, instance, camera.url), instance
    )
    received: list[DetectionsMessage] = []
    counter = asyncio.create_task(_count_detections(mosquitto, topic_prefix, received))
    try:
        async with observing(mosquitto.port, topic_prefix) as obs:
            await obs.until(
                lambda s: (
                    camera.connections >= 3 and (s.stat("detector", instance, "frames_published") or 0) > 30
                ),
                START_S,
                f"the detector reconnects to a stream that dropped\n{processes.logs()}",
            )
            status = await obs.ping("detector", instance)
    finally:
        counter.cancel()
        await asyncio.gather(counter, return_exceptions=True)
    assert detector.alive, detector.log_tail()
    assert status.state == "online", status
    assert received, "detections were published"
    assert len(received) <= camera.frames_sent


async def test_stalled_live_stream_is_reported(
    mosquitto: Mosquitto,
    topic_prefix: str,
    processes: Processes,
    camera_factory: Callable[[list[StreamPlan]], MjpegCamera],
) -> None:
    camera = camera_factory([StreamPlan(frames=10, stall=True), StreamPlan(frames=1000)])
    instance = f"det-{uuid.uuid4().hex[:6]}"
    detector = processes.start(
        "detector", detector_env(mosquitto, topic_prefix, instance, camera.url), instance
    )
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: (s.stat("detector", instance, "frames_published") or 0) >= 5,
            START_S,
            f"frames before the stall\n{processes.logs()}",
        )
        await obs.until(lambda s: camera.stalled_at is not None, START_S, "the camera stalls")
        assert camera.stalled_at is not None
        # the scenario's clock: the state is checked STALL_REPORT_S into the stall
        await asyncio.sleep(max(0.0, camera.stalled_at + STALL_REPORT_S - time.monotonic()))
        history = obs.seen.statuses.get(("detector", instance), [])
        degraded = [m for m in history if m.state == "degraded"]
        assert degraded or camera.connections >= 2, (
            f"{STALL_REPORT_S} s into the stall: state {history[-1].state if history else None}, "
            f"{camera.connections} connection(s)"
        )
    assert detector.alive, detector.log_tail()


def _write_video(path: Path, frames: int) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, (FRAME_W, FRAME_H))
    image = np.full((FRAME_H, FRAME_W, 3), 90, np.uint8)
    for i in range(frames):
        image[:, :, 0] = i % 255
        writer.write(image)
    writer.release()


async def test_file_that_ends_or_is_truncated_stops_cleanly(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes, tmp_path: Path
) -> None:
    """A file source that ends (here: a video cut off in the middle of a frame) publishes what it could
    decode, then the detector stops with exit code 0 and a retained ``offline`` status."""
    whole = tmp_path / "clip.avi"
    _write_video(whole, 40)
    data = whole.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2 + 123])  # half a file, ending inside a frame
    instance = f"det-{uuid.uuid4().hex[:6]}"
    detector = processes.start(
        "detector",
        detector_env(mosquitto, topic_prefix, instance, str(cut), REALTIME="false"),
        instance,
    )
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: detector.returncode is not None and s.state("detector", instance) == "offline",
            START_S,
            f"the detector ends with the file\n{detector.log_tail()}",
        )
        final = obs.seen.status("detector", instance)
    assert detector.returncode == 0, detector.log_tail()
    assert final is not None
    assert 5 <= final.stats["frames_published"] < 40, final.stats


async def test_garbage_file_stops_with_a_clear_error(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes, tmp_path: Path
) -> None:
    garbage = tmp_path / "camera.avi"
    garbage.write_bytes(np.random.default_rng(7).integers(0, 256, 200_000, dtype=np.uint8).tobytes())
    instance = f"det-{uuid.uuid4().hex[:6]}"
    detector = processes.start(
        "detector",
        detector_env(mosquitto, topic_prefix, instance, str(garbage), REALTIME="false"),
        instance,
    )
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: detector.returncode is not None and s.state("detector", instance) == "offline",
            START_S,
            f"the detector stops and says so\n{detector.log_tail()}",
        )
    assert detector.returncode != 0
    assert str(garbage) in detector.log_tail(), detector.log_tail()
