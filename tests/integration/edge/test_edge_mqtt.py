"""Detector -> tracker over a real Mosquitto, as processes, checked against the PETS09 ground truth.

Also: malformed payloads and an unknown schema version on the tracker's input are counted and skipped while
it keeps tracking; a config with an error is refused and the last good one kept; SIGTERM publishes the
retained ``offline`` status.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import numpy as np
import pytest
from campus_shared.codec import encode
from campus_shared.config import CameraConfig
from campus_shared.geometry import iou_xyxy
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.paths import default_data_dir
from campus_shared.runtime import utc_now
from campus_shared.schemas.v1 import ConfigMessage, StatusMessage, TracksMessage
from campus_shared.topics import TopicTree

from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

FRAMES = 120
PETS = default_data_dir() / "pets09_s2l1"


def pets_file(name: str) -> Path:
    path = PETS / name
    if not path.exists():
        pytest.fail(f"PETS09 data not found: looked for {path} (set up ../shared/data or run make data)")
    return path


def gt_boxes(frames: int) -> dict[int, np.ndarray]:
    """1-based frame -> (K, 4) xyxy pixels of the evaluated gt people (conf == 1)."""
    rows = np.loadtxt(pets_file("gt/gt.txt"), delimiter=",")
    rows = rows[(rows[:, 6] == 1) & (rows[:, 0] <= frames)]
    out: dict[int, np.ndarray] = {}
    for f in np.unique(rows[:, 0]).astype(int):
        r = rows[rows[:, 0] == f]
        out[f] = np.stack([r[:, 2], r[:, 3], r[:, 2] + r[:, 4], r[:, 3] + r[:, 5]], axis=1)
    return out


def service_env(broker: Mosquitto, root: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAMPUS_")}
    for svc in ("DETECTOR", "TRACKER"):
        env[f"CAMPUS_{svc}_MQTT__PORT"] = str(broker.port)
        env[f"CAMPUS_{svc}_MQTT__TOPIC_ROOT"] = root
        env[f"CAMPUS_{svc}_HEARTBEAT_S"] = "0.5"
        env[f"CAMPUS_{svc}_INSTANCE"] = "it"
    return env


def start(module: str, env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", module], env=env)


@pytest.fixture
def processes() -> Iterator[list[subprocess.Popen[bytes]]]:
    procs: list[subprocess.Popen[bytes]] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait(10)


@pytest.fixture
async def observer(mosquitto: Mosquitto, topic_prefix: str) -> AsyncIterator[MqttBus]:
    bus = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix))
    task = asyncio.create_task(bus.run())
    await bus.wait_connected(10)
    yield bus
    await bus.close()
    await asyncio.gather(task, return_exceptions=True)


async def wait_status(sub: object, pred: object, timeout_s: float = 30.0) -> StatusMessage:
    async with asyncio.timeout(timeout_s):
        while True:
            d = await sub.get()  # type: ignore[attr-defined]
            if pred(d.message):  # type: ignore[operator]
                return d.message  # type: ignore[no-any-return]


async def test_detector_to_tracker_over_mqtt_matches_ground_truth(
    mosquitto: Mosquitto, topic_prefix: str, observer: MqttBus, processes: list[subprocess.Popen[bytes]]
) -> None:
    topics = TopicTree(topic_prefix)
    env = service_env(mosquitto, topic_prefix)
    env.update(
        CAMPUS_DETECTOR_SOURCE=str(pets_file("vtest.avi")),
        CAMPUS_DETECTOR_REALTIME="false",
        CAMPUS_DETECTOR_MAX_FRAMES=str(FRAMES),
        CAMPUS_DETECTOR_SOURCE_FPS="7",
    )
    tracks_sub = observer.subscribe(topics.tracks("cam1"))
    tracker_status = observer.subscribe(topics.status("tracker", "it"))
    processes.append(start("campus_tracker", env))
    await wait_status(tracker_status, lambda m: m.state == "online")

    # Garbage and a message from the future on the tracker's input: counted, skipped, tracker keeps going.
    det_topic = topics.detections("cam1")
    await observer.publish_raw(det_topic.name, b"\x00not json", qos=0, retain=False)
    future = {"schema_version": 2, "schema_name": "campus.detections", "captured_at": "2026-01-01T00:00:00Z"}
    await observer.publish_raw(det_topic.name, json.dumps(future).encode(), qos=0, retain=False)

    processes.append(start("campus_detector", env))
    frames: dict[int, TracksMessage] = {}
    async with asyncio.timeout(120):
        while len(frames) < FRAMES:
            d = await tracks_sub.get()
            frames[d.message.frame_index + 1] = d.message
            if processes[1].poll() is not None and tracks_sub.qsize() == 0:
                break
    assert processes[1].wait(30) == 0, "the detector should end cleanly at max_frames"
    assert len(frames) >= FRAMES * 0.95, f"only {len(frames)} of {FRAMES} frames came through"

    gt = gt_boxes(FRAMES)
    matched = total_gt = total_hyp = 0
    for f, boxes in gt.items():
        msg = frames.get(f)
        hyp = np.array(
            [
                [
                    t.box_xyxy_norm[0] * 768,
                    t.box_xyxy_norm[1] * 576,
                    t.box_xyxy_norm[2] * 768,
                    t.box_xyxy_norm[3] * 576,
                ]
                for t in (msg.tracks if msg else ())
                if t.class_id == 0
            ]
        ).reshape(-1, 4)
        total_gt += len(boxes)
        total_hyp += len(hyp)
        if len(hyp):
            matched += int(((iou_xyxy(boxes, hyp) >= 0.5).any(axis=1)).sum())
    recall, precision = matched / total_gt, matched / max(total_hyp, 1)
    assert recall >= 0.75, f"tracks cover only {recall:.0%} of the gt people"
    assert precision >= 0.75, f"only {precision:.0%} of the tracks are on a gt person"

    status = await wait_status(tracker_status, lambda m: m.stats.get("cam1.frames", 0) >= len(frames))
    assert status.stats["mqtt_invalid"] >= 2, "both bad payloads are counted"
    assert processes[0].poll() is None, "the tracker must survive bad input"

    processes[0].send_signal(signal.SIGTERM)
    assert processes[0].wait(30) == 0
    offline = await wait_status(tracker_status, lambda m: m.state == "offline")
    assert offline.service == "tracker"


async def test_tracker_applies_newer_config_and_keeps_last_good(
    mosquitto: Mosquitto, topic_prefix: str, observer: MqttBus, processes: list[subprocess.Popen[bytes]]
) -> None:
    topics = TopicTree(topic_prefix)
    env = service_env(mosquitto, topic_prefix)
    status = observer.subscribe(topics.status("tracker", "it"))
    processes.append(start("campus_tracker", env))
    await wait_status(status, lambda m: m.state == "online")

    def config_message(revision: int) -> ConfigMessage:
        cfg = CameraConfig(camera_id="cam1", name="Gate", revision=revision)
        return ConfigMessage(captured_at=utc_now(), producer="test/it", camera_id="cam1", config=cfg)

    await observer.publish(topics.config("cam1"), config_message(3))
    await wait_status(status, lambda m: m.config_revisions.get("cam1") == 3)
    good = encode(config_message(4))
    shown = f'"conf_thres":{CameraConfig(camera_id="cam1", name="Gate").detector.conf_thres}'.encode()
    bad = good.replace(shown, b'"conf_thres":4.0')
    assert bad != good
    await observer.publish_raw(topics.config("cam1").name, bad, qos=1, retain=True)
    refused = await wait_status(status, lambda m: "cam1" in m.config_errors)
    assert refused.config_revisions["cam1"] == 3
    assert refused.state == "degraded"
    assert "revision 4" in refused.config_errors["cam1"]
    await observer.publish(topics.config("cam1"), config_message(2))  # older: ignored
    await observer.publish(topics.config("cam1"), config_message(5))
    applied = await wait_status(status, lambda m: m.config_revisions.get("cam1") == 5)
    assert not applied.config_errors
    await observer.publish_raw(
        topics.config("cam1").name, b"", qos=1, retain=True
    )  # clear the retained config
