"""Issue 14, attack 5, as a property: every config the shared model accepts can be applied by a running
edge box. Hypothesis generates valid camera configs across the bounds (every shipped detector and
embedder, network inputs from 64 to 1280, any class subset, tracker overrides, zones, lines with handoffs,
seed and homography calibrations, extreme frame sizes); each is published as the next retained revision to
a ``python -m campus_detector`` and a ``python -m campus_tracker`` process, and both must report it
applied, with no config error, and stay alive.

Hypothesis draws the configs (``database=None``: nothing is stored between runs); they are applied in
order afterwards, since the services keep state between examples. A failure prints the document.
"""

from __future__ import annotations

import asyncio
import functools
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from campus_shared import bounds
from campus_shared.config import CameraConfig
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.paths import default_data_dir
from campus_shared.runtime import utc_now
from campus_shared.schemas.v1 import ConfigMessage
from campus_shared.topics import TopicTree
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.integration.faults.procs import START_S, Observed, Processes, observing, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CAM = "cam1"
CLIP = "pets09_s2l1/vtest.avi"
#: Configs generated and applied (each one a model load on the detector).
EXAMPLES = 25
#: Seconds both services may take to report one revision on a loaded machine.
APPLY_S = 90.0

_UNIT = st.floats(0.0, 1.0)
_SIDE = st.integers(bounds.INPUT_SIDE_MIN_PX // 32, bounds.INPUT_SIDE_MAX_PX // 32).map(lambda k: k * 32)
_FRAME = st.integers(bounds.FRAME_SIDE_MIN_PX, bounds.FRAME_SIDE_MAX_PX)


@st.composite
def _rectangle(draw: st.DrawFn) -> list[list[float]]:
    x0 = draw(st.floats(0.0, 0.8))
    y0 = draw(st.floats(0.0, 0.8))
    w = draw(st.floats(0.05, 1.0 - x0))
    h = draw(st.floats(0.05, 1.0 - y0))
    return [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]]


@st.composite
def _zones(draw: st.DrawFn) -> list[dict[str, Any]]:
    n = draw(st.integers(0, 3))
    return [
        {
            "name": f"zone{i}",
            "polygon": draw(_rectangle()),
            "anchor": draw(st.sampled_from(["foot", "center"])),
            "min_inside_s": draw(st.floats(0.0, 600.0)),
            "capacity": draw(st.none() | st.integers(1, bounds.MAX_ZONE_CAPACITY)),
            "density_limit_ppm2": draw(st.none() | st.floats(0.01, bounds.MAX_DENSITY_PPM2)),
        }
        for i in range(n)
    ]


@st.composite
def _lines(draw: st.DrawFn) -> list[dict[str, Any]]:
    n = draw(st.integers(0, 2))
    out = []
    for i in range(n):
        start = [draw(_UNIT), draw(_UNIT)]
        end = [min(1.0, start[0] + 0.1), draw(_UNIT)]
        handoff = draw(st.booleans())
        out.append(
            {
                "name": f"line{i}",
                "start": start,
                "end": end,
                "min_travel_norm": draw(st.floats(0.0, 0.5)),
                "handoff": handoff,
                "exit_direction": draw(st.sampled_from(["left_to_right", "right_to_left"])),
                "associations": [{"camera_id": "cam2", "line": "gate"}] if handoff else [],
            }
        )
    return out


@st.composite
def _calibration(draw: st.DrawFn) -> dict[str, Any] | None:
    kind = draw(st.sampled_from(["none", "seed", "homography"]))
    if kind == "none":
        return None
    if kind == "seed":
        scale = st.floats(1.0, bounds.SEED_SCALE_MAX_ABS)
        offset = st.floats(-bounds.SEED_OFFSET_MAX_ABS, bounds.SEED_OFFSET_MAX_ABS)
        return {
            "method": "seed",
            "scale": [draw(scale), draw(scale)],
            "angle_deg": draw(st.floats(-360.0, 360.0)),
            "offset": [draw(offset), draw(offset)],
            "metres_per_map_px": draw(st.floats(0.001, bounds.SEED_METRES_PER_PX_MAX)),
        }
    width_m = draw(st.floats(1.0, 1000.0))
    height_m = draw(st.floats(1.0, 1000.0))
    corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    return {
        "method": "homography",
        "pairs": [{"image": [x, y], "map_m": [x * width_m, y * height_m]} for x, y in corners],
    }


@st.composite
def camera_configs(draw: st.DrawFn) -> dict[str, Any]:
    """A camera config document inside the bounds (``CameraConfig`` accepts it)."""
    model = draw(st.sampled_from(sorted(bounds.DETECTOR_MODELS)))
    classes = draw(
        st.sets(st.integers(0, bounds.DETECTOR_MODELS[model].class_count - 1), min_size=1, max_size=80)
    )
    tracker = draw(
        st.fixed_dictionaries(
            {},
            optional={
                "track_high_thresh": st.floats(0.3, 1.0),
                "track_low_thresh": st.floats(0.0, 0.3),
                "new_track_thresh": _UNIT,
                "match_thresh": st.floats(0.01, 1.0),
                "low_match_thresh": st.floats(0.01, 1.0),
                "track_buffer_s": st.floats(0.0, 600.0),
                "aspect_ratio_thresh": st.floats(0.01, bounds.MAX_ASPECT_RATIO),
                "min_box_frac": st.floats(0.0, 1.0),
                "kalman_fps_scaling": st.floats(0.0, 2.0),
                "motion_compensation": st.booleans(),
                "motion_min_pairs": st.floats(1.0, 1000.0),
                "fuse_score": st.booleans(),
                "nsa_kalman": st.booleans(),
                "std_weight_position": st.floats(0.0, bounds.MAX_KALMAN_WEIGHT),
                "std_weight_velocity": st.floats(0.0, bounds.MAX_KALMAN_WEIGHT),
                "output_box": st.sampled_from(["detection", "kalman"]),
                "appearance_weight": _UNIT,
                "appearance_thresh": st.floats(0.0, 2.0),
                "ema_alpha": _UNIT,
                "appearance_veto_thresh": _UNIT,
            },
        )
    )
    return {
        "camera_id": CAM,
        "name": "Property",
        "source": CLIP,
        "frame_size_px": [draw(_FRAME), draw(_FRAME)],
        "detector": {
            "model": model,
            "input_size_hw": [draw(_SIDE), draw(_SIDE)],
            "conf_thres": draw(_UNIT),
            "iou_thres": draw(st.floats(0.01, 1.0)),
            "classes": sorted(classes),
            "cmc_method": draw(st.sampled_from(["none", "sparse_flow"])),
            "embed_every_s": draw(st.floats(0.0, 600.0)),
            "embedding_model": draw(st.sampled_from(sorted(bounds.EMBEDDING_MODELS))),
            "max_embeddings_per_frame": draw(st.integers(0, 256)),
        },
        "tracker": tracker,
        "reid": {
            "retention_s": draw(st.floats(1.0, bounds.MAX_DURATION_S)),
            "samples_k": draw(st.integers(1, 200)),
        },
        "scene": {
            "unattended_after_s": draw(st.floats(0.1, 3600.0)),
            "stitch_s": draw(st.floats(0.0, 60.0)),
            "speed_time_constant_s": draw(st.floats(0.1, 60.0)),
        },
        "zones": draw(_zones()),
        "lines": draw(_lines()),
        "remove_areas": [{"name": "remove", "polygon": draw(_rectangle())}] if draw(st.booleans()) else [],
        "map_calibration": draw(_calibration()),
    }


def _draw_configs() -> list[CameraConfig]:
    drawn: list[CameraConfig] = []

    @given(camera_configs())
    @settings(max_examples=EXAMPLES, database=None, deadline=None, suppress_health_check=list(HealthCheck))
    def collect(document: dict[str, Any]) -> None:
        drawn.append(CameraConfig.model_validate(document))  # raises (and fails the test) if refused

    collect()
    return drawn


@pytest.fixture
def processes(tmp_path: Path) -> Iterator[Processes]:
    procs = Processes(tmp_path)
    yield procs
    procs.stop_all()


def _applied(seen: Observed, service: str, instance: str, revision: int) -> bool:
    status = seen.status(service, instance)
    return status is not None and status.config_revisions.get(CAM) == revision


def _both_applied(seen: Observed, *, det: str, trk: str, revision: int) -> bool:
    return _applied(seen, "detector", det, revision) and _applied(seen, "tracker", trk, revision)


async def test_every_valid_config_is_applied_by_a_running_detector_and_tracker(
    mosquitto: Mosquitto, topic_prefix: str, processes: Processes, tmp_path: Path
) -> None:
    configs = _draw_configs()
    assert len(configs) >= EXAMPLES // 2, "hypothesis drew the configs"
    if not (default_data_dir() / CLIP).is_file():
        pytest.fail(f"the PETS09 clip is not at {default_data_dir() / CLIP}")
    initial = tmp_path / f"{CAM}.json"
    initial.write_text(
        CameraConfig(camera_id=CAM, name="Property", revision=1, source=CLIP).model_dump_json()
    )
    det = f"det-{uuid.uuid4().hex[:6]}"
    trk = f"trk-{uuid.uuid4().hex[:6]}"
    port, root = mosquitto.port, topic_prefix
    detector = processes.start(
        "detector",
        service_env(
            "detector",
            instance=det,
            CAMERA_ID=CAM,
            CONFIG_FILE=str(initial),
            MEDIA_DIR=str(default_data_dir()),
            SOURCE_FPS="7",
            STOP_AT_END="false",
            INTRA_OP_THREADS="1",
            port=port,
            topic_root=root,
        ),
        det,
    )
    tracker_env = service_env("tracker", port=port, topic_root=root, instance=trk, CAMERAS=CAM)
    tracker = processes.start("tracker", tracker_env, trk)
    bus = MqttBus(MqttSettings(port=mosquitto.port, topic_root=topic_prefix))
    topic = TopicTree(topic_prefix).config(CAM)
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: _applied(s, "detector", det, 1) and s.status("tracker", trk) is not None,
            START_S,
            f"the detector and the tracker run\n{processes.logs()}",
        )
        runner = asyncio.create_task(bus.run())
        try:
            await bus.wait_connected(START_S)
            for n, drawn in enumerate(configs):
                revision = n + 2
                config = drawn.model_copy(update={"revision": revision})
                message = ConfigMessage(
                    camera_id=CAM, captured_at=utc_now(), producer="test/property", config=config
                )
                await bus.publish(topic, message)
                shown = config.model_dump_json()
                try:
                    await obs.until(
                        functools.partial(_both_applied, det=det, trk=trk, revision=revision),
                        APPLY_S,
                        f"revision {revision} applied by both\n{shown}",
                    )
                except AssertionError as exc:
                    raise AssertionError(f"{exc}\n{processes.logs()}") from exc
                for service, instance in (("detector", det), ("tracker", trk)):
                    status = obs.seen.status(service, instance)
                    assert status is not None
                    assert CAM not in status.config_errors, (service, status.config_errors, shown)
                assert detector.alive, detector.log_tail()
                assert tracker.alive, tracker.log_tail()
        finally:
            await bus.close()
            runner.cancel()
