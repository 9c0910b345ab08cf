"""deploy/mosquitto/mqtt_auth.py: users, ACL rendering from the template, Mosquitto password hashes."""

from __future__ import annotations

import base64
import hashlib
import json
from pathlib import Path

import pytest

from tests.support.scripts import load_script

auth = load_script("mqtt_auth", "deploy/mosquitto/mqtt_auth.py")


def _template() -> dict[str, tuple[str, ...]]:
    result: dict[str, tuple[str, ...]] = auth.parse_template(auth.DEFAULT_TEMPLATE.read_text())
    return result


def _blocks(acl: str) -> dict[str, list[str]]:
    blocks: dict[str, list[str]] = {}
    current: list[str] = []
    for line in acl.splitlines():
        if line.startswith("user "):
            current = blocks.setdefault(line.split()[1], [])
        elif line.startswith("topic "):
            current.append(line)
    return blocks


def test_users_per_service_and_per_camera() -> None:
    names = [u.name for u in auth.campus_users(["cam1", "gate-2"])]
    assert names == [
        "config-api", "reid", "ingest", "homeassistant",
        "detector-cam1", "tracker-cam1", "detector-gate-2", "tracker-gate-2",
    ]  # fmt: skip
    assert "homeassistant" not in [u.name for u in auth.campus_users(["cam1"], with_homeassistant=False)]


@pytest.mark.parametrize("cameras", [["Cam1"], ["cam/1"], ["cam1", "cam1"], ["+"]])
def test_bad_camera_ids_are_refused(cameras: list[str]) -> None:
    with pytest.raises(auth.MqttAuthError):
        auth.campus_users(cameras)


def test_edge_users_only_get_their_own_camera() -> None:
    acl = auth.render_acl(auth.campus_users(["cam1", "cam2"]), _template(), topic_root="campus/v1")
    blocks = _blocks(acl)
    for user in ("detector-cam1", "tracker-cam1"):
        rules = blocks[user]
        assert rules, user
        assert all("cam2" not in rule and "/+/" not in rule and "#" not in rule for rule in rules), rules
    assert "topic write campus/v1/cameras/cam1/detections" in blocks["detector-cam1"]
    assert "topic read campus/v1/cameras/cam1/detections" in blocks["tracker-cam1"]
    assert "topic write campus/v1/reid/handoffs" in blocks["tracker-cam1"]
    assert "topic readwrite campus/v1/status/tracker/cam1" in blocks["tracker-cam1"]


def test_campus_services_get_their_heartbeat_and_commands() -> None:
    blocks = _blocks(auth.render_acl(auth.campus_users([]), _template(), topic_root="t-1/campus/v1"))
    assert "topic readwrite t-1/campus/v1/status/config-api/+" in blocks["config-api"]
    assert "topic read t-1/campus/v1/commands/reid/+" in blocks["reid"]
    assert not any("status/homeassistant" in r for r in blocks["homeassistant"])
    assert "topic readwrite homeassistant/#" in blocks["ingest"]


def test_render_refuses_bad_prefixes_and_unknown_placeholders() -> None:
    users = auth.campus_users(["cam1"])
    with pytest.raises(auth.MqttAuthError):
        auth.render_acl(users, _template(), topic_root="campus/#")
    with pytest.raises(auth.MqttAuthError):
        auth.render_acl(users, {**_template(), "reid": ("topic read {nope}/x",)})
    with pytest.raises(auth.MqttAuthError, match="does not have"):
        auth.render_acl(users, {**_template(), "reid": ("topic read {root}/cameras/{camera}/x",)})


@pytest.mark.parametrize(
    "text",
    ["topic read x", "[a]\ntopic read", "[a]\ntopic delete x", "[a]\ntopic read x\n[a]\ntopic read y"],
)
def test_template_errors_name_the_line(text: str) -> None:
    with pytest.raises(auth.MqttAuthError, match="line"):
        auth.parse_template(text)


def test_password_hash_is_mosquitto_pbkdf2_sha512() -> None:
    salt = bytes(range(12))
    hashed = auth.hash_password("s3cret", salt=salt)
    _, version, iterations, salt_b64, digest_b64 = hashed.split("$")
    assert (version, iterations) == ("7", "101")
    assert base64.b64decode(salt_b64) == salt
    assert base64.b64decode(digest_b64) == hashlib.pbkdf2_hmac("sha512", b"s3cret", salt, 101)
    assert auth.hash_password("s3cret") != auth.hash_password("s3cret")  # random salt


def test_generate_keeps_existing_passwords(tmp_path: Path) -> None:
    first = auth.generate(tmp_path, ["cam1"])
    assert set(first.new_passwords) == {u.name for u in first.users}
    kept = auth.password_file(tmp_path, "reid").read_text()
    auth.password_file(tmp_path, "ingest").unlink()
    second = auth.generate(tmp_path, ["cam1"])
    assert second.new_passwords == ("ingest",)
    assert auth.password_file(tmp_path, "reid").read_text() == kept
    clients = json.loads((tmp_path / "mqtt_dynsec").read_text())["clients"]
    assert sorted(c["username"] for c in clients) == sorted(u.name for u in second.users)
    assert (tmp_path.stat().st_mode & 0o777) == 0o700
