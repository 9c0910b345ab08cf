from __future__ import annotations

import datetime as dt

import pytest
from campus_shared.codec import encode
from campus_shared.config import CameraConfig
from campus_shared.errors import CampusError, ConfigError, MessageError
from campus_shared.live_config import ConfigFollower
from campus_shared.runtime import (
    RateMeter,
    Sequencer,
    Service,
    ServiceSettings,
    _settings_help,
    known_cause,
    leaf_errors,
    load_settings,
    service_main,
    unknown_env_vars,
)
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


def test_a_known_failure_is_one_line_and_a_bug_is_not() -> None:
    nested = ExceptionGroup(
        "unhandled errors in a TaskGroup",
        [ExceptionGroup("inner", [ConfigError("video file /nope.mp4 not found")])],
    )
    assert known_cause(nested) == "video file /nope.mp4 not found"
    twice = ExceptionGroup("g", [ConfigError("a"), ConfigError("a"), ConfigError("b")])
    assert known_cause(twice) == "a; b"
    bug = ExceptionGroup("g", [ConfigError("a"), KeyError("x")])
    assert known_cause(bug) is None, "a bug keeps its traceback"
    assert known_cause(ValueError("x")) is None
    assert leaf_errors(nested)[0].args == ("video file /nope.mp4 not found",)


def test_help_shows_real_defaults() -> None:
    text = _settings_help(DemoSettings)
    assert "PydanticUndefined" not in text
    assert "CAMPUS_DEMO_CAMERA [default: cam1]" in text
    instance = DemoSettings.model_fields["instance"].get_default(call_default_factory=True, validated_data={})
    assert f"CAMPUS_DEMO_INSTANCE [default: {instance}]" in text


def test_service_main_reports_a_failed_check_in_one_line(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.delenv("CAMPUS_DEMO_CAMERA", raising=False)

    def never_built(settings: DemoSettings) -> Service:
        raise AssertionError("a failed check must not build the service")

    code = service_main(
        "demo", "a test service", DemoSettings, never_built, lambda s: ["source x not found"], []
    )
    assert code == 2
    errors = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert errors == ["demo cannot start: source x not found"]
