"""Issue 14, attacks 5 and 6 on the edge box: ``python -m campus_detector`` processes on the session's
Mosquitto, fed retained configs as the config API (or anyone who can publish there) would send them.

- A config whose stream host is a name that resolves to the box itself is not followed: the detector opens
  no connection to the (loopback) service behind it, reports why in its status and keeps its last good
  config and source. The same config on a detector whose settings allow local sources does connect: the
  refusal is the guard's, not an unreachable address.
- A config the detector cannot apply (a model the box does not have, a media file that is not there) keeps
  the last good one, reported in status; the class id of 10^40 that killed the detector on main is refused
  on arrival; a good revision after all that is applied.
- A tracker (``python -m campus_tracker``) given a config whose map calibration cannot be fitted reports it
  and keeps the config it runs (on main it took the revision and would have failed on the next frame).
"""

from __future__ import annotations

import asyncio
import json
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from campus_shared.config import CameraConfig
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.paths import default_data_dir, default_models_dir
from campus_shared.runtime import utc_now
from campus_shared.schemas.v1 import ConfigMessage
from campus_shared.topics import TopicTree

from tests.integration.faults.cameras import MjpegCamera, StreamPlan
from tests.integration.faults.procs import START_S, Observed, Processes, observing, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CLIP = "pets09_s2l1/vtest.avi"
#: Seconds a detector may take to load a model and report a new revision on a loaded machine.
APPLY_S = 90.0


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    yield procs
    procs.stop_all()


@pytest.fixture
def camera() -> Iterator[MjpegCamera]:
    cam = MjpegCamera([StreamPlan(frames=100_000)])
    yield cam
    cam.close()


def _clip_dir() -> Path:
    data = default_data_dir()
    if not (data / CLIP).is_file():
        pytest.fail(f"the PETS09 clip is not at {data / CLIP}")
    return data


def _config(camera_id: str, revision: int, **fields: Any) -> CameraConfig:
    return CameraConfig(camera_id=camera_id, name=f"{camera_id} r{revision}", revision=revision, **fields)


def _start_detector(
    processes: Processes, broker: Mosquitto, root: str, tmp: Path, camera_id: str, **extra: str
) -> str:
    instance = f"det-{uuid.uuid4().hex[:6]}"
    initial = tmp / f"{camera_id}.json"
    initial.write_text(_config(camera_id, 1, source=CLIP).model_dump_json(), encoding="utf-8")
    env = service_env(
        "detector",
        port=broker.port,
        topic_root=root,
        instance=instance,
        CAMERA_ID=camera_id,
        CONFIG_FILE=str(initial),
        MEDIA_DIR=str(_clip_dir()),
        SOURCE_FPS="7",
        STOP_AT_END="false",
        INTRA_OP_THREADS="1",
        **extra,
    )
    processes.start("detector", env, instance)
    return instance


async def _publish(bus: MqttBus, root: str, config: CameraConfig) -> None:
    topic = TopicTree(root).config(config.camera_id)
    msg = ConfigMessage(
        camera_id=config.camera_id, captured_at=utc_now(), producer="test/hostile", config=config
    )
    await bus.publish(topic, msg)


def _state(seen: Observed, instance: str, camera_id: str) -> tuple[int | None, str]:
    status = seen.status("detector", instance)
    if status is None:
        return None, ""
    return status.config_revisions.get(camera_id), status.config_errors.get(camera_id, "")


async def test_a_config_leading_to_the_box_itself_is_not_followed(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes, camera: MjpegCamera, tmp_path: Path
) -> None:
    host = socket.gethostname()  # a name (the API accepts it) whose addresses are the box's own
    port = camera.url.split(":")[2].split("/")[0]
    url = f"http://{host}:{port}/stream.mjpg"
    guarded = _start_detector(processes, mosquitto, topic_prefix, tmp_path, "cam1")
    allowed = _start_detector(
        processes, mosquitto, topic_prefix, tmp_path, "cam2", ALLOW_LOCAL_SOURCES="true"
    )
    bus = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix))
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: _state(s, guarded, "cam1")[0] == 1 and _state(s, allowed, "cam2")[0] == 1,
            START_S,
            f"both detectors run revision 1\n{processes.logs()}",
        )
        runner = _run(bus)
        try:
            await bus.wait_connected(START_S)
            await _publish(bus, topic_prefix, _config("cam1", 2, source=url))
            await _publish(bus, topic_prefix, _config("cam2", 2, source=url))
            await obs.until(
                lambda s: _state(s, allowed, "cam2")[0] == 2 and camera.connections >= 1,
                APPLY_S,
                f"the detector allowed local sources follows the config\n{processes.logs()}",
            )
            await obs.until(
                lambda s: "not applied" in _state(s, guarded, "cam1")[1],
                APPLY_S,
                f"the guarded detector reports the refused source\n{processes.logs()}",
            )
        finally:
            await bus.close()
            runner.cancel()
        revision, error = _state(obs.seen, guarded, "cam1")
        assert revision == 1, "the last good config is kept"
        assert "revision 2" in error
        assert "box's own" in error or "loopback" in error, error
        frames_before = obs.seen.status("detector", guarded)
        assert frames_before is not None
        await obs.until(
            lambda s: (
                (s.stat("detector", guarded, "frames_published") or 0)
                > (frames_before.stats.get("frames_published") or 0)
            ),
            START_S,
            "the guarded detector keeps publishing from its last good source",
        )
    assert camera.connections == 1, "only the detector that allows local sources connected"


async def test_configs_a_box_cannot_apply_keep_the_last_good_one(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes, tmp_path: Path
) -> None:
    models = tmp_path / "models"  # the box has the default detector and embedder only
    models.mkdir()
    for name in ("yolox_nano_dynamic_hw.onnx", "osnet_x0_25_msmt17.onnx"):
        (models / name).symlink_to(default_models_dir() / name)
    instance = _start_detector(processes, mosquitto, topic_prefix, tmp_path, "cam1", MODELS_DIR=str(models))
    bus = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix))
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: _state(s, instance, "cam1")[0] == 1, START_S, f"revision 1\n{processes.logs()}"
        )
        runner = _run(bus)
        try:
            await bus.wait_connected(START_S)
            missing_model = _config("cam1", 2, source=CLIP, detector={"model": "picodet_s_416_coco.onnx"})
            await _publish(bus, topic_prefix, missing_model)
            await obs.until(
                lambda s: "revision 2 not applied" in _state(s, instance, "cam1")[1],
                APPLY_S,
                f"a model the box lacks is reported\n{processes.logs()}",
            )
            await _publish(bus, topic_prefix, _config("cam1", 3, source="pets09_s2l1/missing.avi"))
            await obs.until(
                lambda s: "revision 3 not applied" in _state(s, instance, "cam1")[1],
                APPLY_S,
                f"a media file that is not there is reported\n{processes.logs()}",
            )
            # the payload that killed the detector on main (OverflowError in the class filter)
            document = json.loads(_config("cam1", 4, source=CLIP).model_dump_json())
            document["detector"]["classes"] = [10**40]
            payload = {
                "camera_id": "cam1",
                "captured_at": utc_now().isoformat(),
                "producer": "test/hostile",
                "config": document,
            }
            topic = TopicTree(topic_prefix).config("cam1").name
            await bus.publish_raw(topic, json.dumps(payload).encode(), qos=1, retain=True)
            await obs.until(
                lambda s: "revision 4 refused" in _state(s, instance, "cam1")[1],
                APPLY_S,
                f"an unrunnable class id is refused on arrival\n{processes.logs()}",
            )
            assert _state(obs.seen, instance, "cam1")[0] == 1
            # revision 3 again, fixed: the box took its previous config back, so it tries the revision again
            await _publish(bus, topic_prefix, _config("cam1", 3, source=CLIP, detector={"conf_thres": 0.35}))
            await obs.until(
                lambda s: _state(s, instance, "cam1") == (3, ""),
                APPLY_S,
                f"a failed revision sent again after a fix is applied\n{processes.logs()}",
            )
            await _publish(bus, topic_prefix, _config("cam1", 5, source=CLIP, detector={"conf_thres": 0.3}))
            await obs.until(
                lambda s: _state(s, instance, "cam1") == (5, ""),
                APPLY_S,
                f"a good revision after the bad ones is applied\n{processes.logs()}",
            )
        finally:
            await bus.close()
            runner.cancel()
    assert all(p.alive for p in processes.started), processes.logs()


def _run(bus: MqttBus) -> asyncio.Task[None]:
    return asyncio.create_task(bus.run())


async def test_a_tracker_keeps_its_config_when_a_new_one_cannot_be_built(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes
) -> None:
    """A homography through four points on one line passes the document's checks on the wire (the API's
    own fit check refuses it, but a config can also come from elsewhere): the tracker reports it and keeps
    the config it runs; the same revision sent again after a fix is applied."""
    instance = f"trk-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "tracker", port=mosquitto.port, topic_root=topic_prefix, instance=instance, CAMERAS="cam1"
    )
    tracker = processes.start("tracker", env, instance)
    collinear = [{"image": [0.1 * k, 0.1 * k], "map_m": [float(k), float(k)]} for k in range(1, 5)]
    bus = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix))
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(lambda s: s.status("tracker", instance) is not None, START_S, "the tracker runs")
        runner = _run(bus)
        try:
            await bus.wait_connected(START_S)
            await _publish(bus, topic_prefix, _config("cam1", 1, zones=[], scene={"stitch_s": 1.0}))
            await obs.until(
                lambda s: _tracker_state(s, instance) == (1, ""), APPLY_S, f"revision 1\n{processes.logs()}"
            )
            bad = _config("cam1", 2, map_calibration={"method": "homography", "pairs": collinear})
            await _publish(bus, topic_prefix, bad)
            await obs.until(
                lambda s: "revision 2 not applied" in _tracker_state(s, instance)[1],
                APPLY_S,
                f"the tracker reports the config it cannot build\n{processes.logs()}",
            )
            assert _tracker_state(obs.seen, instance)[0] == 1
            await _publish(bus, topic_prefix, _config("cam1", 2, zones=[]))  # the same revision, fixed
            await obs.until(
                lambda s: _tracker_state(s, instance) == (2, ""),
                APPLY_S,
                f"the fixed revision\n{processes.logs()}",
            )
        finally:
            await bus.close()
            runner.cancel()
    assert tracker.alive, tracker.log_tail()


def _tracker_state(seen: Observed, instance: str) -> tuple[int | None, str]:
    status = seen.status("tracker", instance)
    if status is None:
        return None, ""
    return status.config_revisions.get("cam1"), status.config_errors.get("cam1", "")
