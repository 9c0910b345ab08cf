from __future__ import annotations

import pytest
from campus_shared.mqtt import MqttBus, MqttSettings
from campus_shared.topics import ANY, TopicError, TopicTree


def test_topic_names_and_policies() -> None:
    t = TopicTree()
    assert t.detections("cam1").name == "campus/v1/cameras/cam1/detections"
    assert (t.detections("cam1").qos, t.detections("cam1").retain) == (0, False)
    assert (t.events("cam1").qos, t.events("cam1").retain) == (1, False)
    assert (t.occupancy("cam1").qos, t.occupancy("cam1").retain) == (1, True)
    assert (t.config("cam1").qos, t.config("cam1").retain) == (1, True)
    assert t.status("tracker", "edge-1").name == "campus/v1/status/tracker/edge-1"
    assert t.status("tracker", "edge-1").retain
    assert t.handoffs("cam1").name == "campus/v1/cameras/cam1/handoffs"
    assert t.handoffs(ANY).name == "campus/v1/cameras/+/handoffs"
    assert t.camera_of(t.handoffs("cam1").name) == "cam1"
    assert t.commands("detector", "all").name == "campus/v1/commands/detector/all"


def test_filters_and_shared_subscriptions() -> None:
    t = TopicTree("t-1234/campus/v1")
    f = t.tracks(ANY)
    assert f.is_filter
    assert f.name == "t-1234/campus/v1/cameras/+/tracks"
    assert f.shared("ingest").name == "$share/ingest/t-1234/campus/v1/cameras/+/tracks"
    with pytest.raises(TopicError, match="retained"):
        t.occupancy(ANY).shared("ingest")


@pytest.mark.parametrize("bad", ["", "Cam1", "a/b", "#", "a+b", "x" * 80, "-x"])
def test_bad_segments_are_refused(bad: str) -> None:
    with pytest.raises(TopicError):
        TopicTree().detections(bad)


def test_camera_and_service_of_topic() -> None:
    t = TopicTree()
    assert t.camera_of("campus/v1/cameras/cam7/tracks") == "cam7"
    assert t.camera_of("other/cameras/cam7/tracks") is None
    assert t.service_instance_of("campus/v1/status/reid/r1") == ("reid", "r1")
    assert t.service_instance_of("campus/v1/cameras/x/tracks") is None


def test_default_consumer_required_covers_every_cameras_handoffs_and_identities() -> None:
    """Handoffs are per camera: the bus's default ``consumer_required`` filters match any camera's."""
    bus = MqttBus(MqttSettings())
    t = TopicTree()
    assert bus._consumer_required(t.handoffs("cam7").name)
    assert bus._consumer_required(t.identity("cam7").name)
    assert not bus._consumer_required(t.tracks("cam7").name)
