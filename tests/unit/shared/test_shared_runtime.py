from __future__ import annotations

import datetime as dt

import pytest
from campus_shared.codec import encode
from campus_shared.config import CameraConfig
from campus_shared.errors import CampusError, MessageError
from campus_shared.live_config import ConfigFollower
from campus_shared.runtime import RateMeter, Sequencer, ServiceSettings, load_settings, unknown_env_vars
from campus_shared.schemas.v1 import ConfigMessage
from pydantic_settings import SettingsConfigDict

AT = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)


class DemoSettings(ServiceSettings):
    model_config = SettingsConfigDict(env_prefix="CAMPUS_DEMO_", env_nested_delimiter="__", extra="forbid")
    camera: str = "cam1"


def test_unknown_env_vars_are_typos() -> None:
    env = {"CAMPUS_DEMO_CAMERA": "x", "CAMPUS_DEMO_MQTT__HOST": "h", "CAMPUS_DEMO_CAMERAS": "y", "OTHER": "1"}
    assert unknown_env_vars(DemoSettings, env) == ["CAMPUS_DEMO_CAMERAS"]


def test_load_settings_names_the_wrong_field(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CAMPUS_DEMO_MQTT__PORT", "not-a-port")
    with pytest.raises(CampusError, match="CAMPUS_DEMO_MQTT__PORT"):
        load_settings(DemoSettings)
    monkeypatch.setenv("CAMPUS_DEMO_MQTT__PORT", "1884")
    monkeypatch.setenv("CAMPUS_DEMO_MQTT__HOTS", "x")
    with pytest.raises(CampusError, match="MQTT__HOTS: Extra inputs"):
        load_settings(DemoSettings)
    monkeypatch.delenv("CAMPUS_DEMO_MQTT__HOTS")
    assert load_settings(DemoSettings).mqtt.port == 1884


def test_sequencer_and_rate_meter() -> None:
    seq = Sequencer()
    assert [seq.next("a"), seq.next("a"), seq.next("b")] == [0, 1, 0]
    meter = RateMeter(window_s=10.0)
    for i in range(21):
        meter.tick(i * 0.5)
    assert meter.rate(10.0) == pytest.approx(2.1, rel=0.01)
    assert meter.rate(100.0) == 0.0


def _msg(revision: int, camera: str = "cam1") -> ConfigMessage:
    return ConfigMessage(
        captured_at=AT,
        producer="api",
        camera_id=camera,
        config=CameraConfig(camera_id=camera, name="n", revision=revision),
    )


def test_config_follower_applies_only_newer_and_keeps_last_good() -> None:
    f = ConfigFollower("cam1", CameraConfig(camera_id="cam1", name="n"))
    assert f.offer(_msg(2)).action == "apply"
    assert f.revision == 2
    assert f.offer(_msg(2)).action == "ignore"
    assert f.offer(_msg(1)).action == "ignore"
    assert f.revision == 2
    good = encode(_msg(5))
    shown = f'"conf_thres":{CameraConfig(camera_id="cam1", name="n").detector.conf_thres}'.encode()
    bad = good.replace(shown, b'"conf_thres":7')
    assert bad != good
    decision = f.offer_invalid(bad, MessageError("t", "invalid at config.detector.conf_thres"))
    assert decision.action == "reject"
    assert decision.revision == 5
    assert f.revision == 2
    assert "revision 5" in str(f.error)
    assert f.offer(_msg(3)).action == "apply"
    assert f.error is None  # the error clears once a good revision is applied
    assert f.offer(_msg(9, camera="cam2")).action == "reject"
    assert f.revision == 3
