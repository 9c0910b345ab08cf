"""The deployed path scores what the offline pipeline scores (issue 15): the detector and tracker services
on a real Mosquitto, a default ``CameraConfig``, ``CAMPUS_DETECTOR_SOURCE_FPS=7``, every frame's tracks
recorded off the tracks topic (``campus_tools.deployed``), against ``campus_tools.pipeline`` with no flags,
both scored with TrackEval on the first 120 PETS09 frames. (The whole clip, both halves and the edge
setting are bench 35's.)"""

from __future__ import annotations

from pathlib import Path

import pytest
from campus_detector.embedding import embedder_wanted
from campus_tools.evaluate import evaluate_frames
from campus_tools.pipeline import camera_for

from tests.support.edge_runs import pets_file, run_both
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

FRAMES = 120
#: Measured on this prefix: MOTA 71.8 / IDF1 76.1 (the whole clip scores higher: bench 35).
MIN_MOTA = 65.0
MIN_IDF1 = 65.0
#: The issue's agreement between the deployed path and the offline pipeline, points.
AGREEMENT = 1.5


def test_deployed_camera_scores_what_the_offline_pipeline_scores(
    mosquitto: Mosquitto, topic_prefix: str, tmp_path: Path
) -> None:
    gt, seqinfo = pets_file("gt", "gt.txt"), pets_file("seqinfo.ini")
    runs = run_both(mqtt_port=mosquitto.port, topic_root=topic_prefix, out_dir=tmp_path, frames=FRAMES)
    deployed = evaluate_frames(gt, seqinfo, runs.deployed_out, 1, FRAMES, mot15=True).combined
    offline = evaluate_frames(gt, seqinfo, runs.offline_out, 1, FRAMES, mot15=True).combined
    assert abs(deployed.mota - offline.mota) <= AGREEMENT, (deployed.mota, offline.mota)
    assert abs(deployed.idf1 - offline.idf1) <= AGREEMENT, (deployed.idf1, offline.idf1)
    assert deployed.mota >= MIN_MOTA, f"deployed MOTA {deployed.mota:.1f}"
    assert deployed.idf1 >= MIN_IDF1, f"deployed IDF1 {deployed.idf1:.1f}"


#: Frames of the handoff-line run (the embedder runs on every near-line box: a shorter prefix keeps it quick).
HANDOFF_FRAMES = 60
HANDOFF_SCENE = Path(__file__).resolve().parents[2] / "scenes" / "pets09_handoff.json"


def test_with_a_handoff_line_the_pipeline_embeds_as_the_deployed_camera_does(
    mosquitto: Mosquitto, topic_prefix: str, tmp_path: Path
) -> None:
    """Issue 15 Build 5: a camera config with a handoff line runs the embedder in the detector service and in
    the offline pipeline alike (``campus_detector.embedding``: same budget, same crops; the tracker gets them
    through float16 either way), so both write the same tracks, row for row."""
    camera = camera_for(HANDOFF_SCENE)
    assert embedder_wanted(camera) is not None, "the scene has no handoff line"
    runs = run_both(
        mqtt_port=mosquitto.port,
        topic_root=topic_prefix,
        out_dir=tmp_path,
        frames=HANDOFF_FRAMES,
        camera=camera,
    )
    assert runs.offline.embeddings > HANDOFF_FRAMES, f"only {runs.offline.embeddings} embeddings"
    assert runs.deployed_rows, "the deployed camera published no tracks"
    assert runs.deployed_rows == runs.offline_rows
