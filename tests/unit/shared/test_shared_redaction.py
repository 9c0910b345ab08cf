"""The URL masker and the secret URL settings type (``campus_shared.redaction``)."""

from __future__ import annotations

import json

import pytest
from campus_shared.redaction import MASK, SecretUrl, mask_url, mask_urls_in
from hypothesis import given
from hypothesis import strategies as st
from pydantic import BaseModel, ConfigDict

SECRET = "s3cr3t-Pw"


@pytest.mark.parametrize(
    ("url", "shown"),
    [
        ("redis://:s3cr3t-Pw@redis:6379/0", "redis://:***@redis:6379/0"),
        ("rediss://campus:s3cr3t-Pw@redis.example.edu/1", "rediss://campus:***@redis.example.edu/1"),
        ("rtsp://admin:s3cr3t-Pw@10.0.0.5:554/stream1", "rtsp://admin:***@10.0.0.5:554/stream1"),
        ("postgresql+asyncpg://campus:s3cr3t-Pw@db/campus", "postgresql+asyncpg://campus:***@db/campus"),
        ("https://s3cr3t-Pw@example.edu/x", "https://***@example.edu/x"),  # a lone userinfo may be a token
        ("rtsp://cam/live?token=s3cr3t-Pw&channel=1", "rtsp://cam/live?token=***&channel=1"),
        ("http://cam/x?User=a&Pass_Word=s3cr3t-Pw", "http://cam/x?User=a&Pass_Word=***"),
        ("rtsp://u:s3cr/3t-Pw@cam/x", "rtsp://u:***@cam/x"),  # an unencoded "/" in the password
        ("rtsp://u:s3cr3t@-Pw@cam/x", "rtsp://u:***@cam/x"),  # an unencoded "@" in the password
        ("rtsp://u:s3cr?3t#-Pw@cam:554/x", "rtsp://u:***@cam:554/x"),
    ],
)
def test_mask_url_hides_the_password_and_keeps_where_it_points(url: str, shown: str) -> None:
    assert mask_url(url) == shown
    assert "3t" not in mask_url(url).replace("stream", "")


@pytest.mark.parametrize(
    "url",
    ["redis://127.0.0.1:6379/0", "/data/clip.mp4", "0", "rtsp://cam/live/a@b", "sqlite+aiosqlite:///./c.db"],
)
def test_mask_url_leaves_urls_without_secrets_alone(url: str) -> None:
    assert mask_url(url) == url


def test_mask_urls_in_a_text_masks_every_url() -> None:
    text = "cannot open 'rtsp://admin:s3cr3t-Pw@cam/x'; redis://:s3cr3t-Pw@h:6379/0 refused"
    masked = mask_urls_in(text)
    assert SECRET not in masked
    assert masked == "cannot open 'rtsp://admin:***@cam/x'; redis://:***@h:6379/0 refused"


#: What a user name is made of (RFC 3986 unreserved), and any printable ASCII a password may hold unencoded.
_USER = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789-._~", max_size=8)
_PASSWORD = st.text(alphabet=st.characters(min_codepoint=33, max_codepoint=126), min_size=6, max_size=24)


@given(user=_USER, password=_PASSWORD)
def test_no_password_survives_masking(user: str, password: str) -> None:
    url = f"rtsp://{user}:{password}@camera.example.edu:554/stream"
    assert mask_url(url) == f"rtsp://{user}:***@camera.example.edu:554/stream"


class _Settings(BaseModel):
    model_config = ConfigDict(frozen=True)

    url: SecretUrl
    other: SecretUrl | None = None


def test_secret_url_prints_dumps_and_serialises_masked() -> None:
    settings = _Settings(url=f"redis://:{SECRET}@redis:6379/0")
    for shown in (str(settings), repr(settings), settings.model_dump_json(), str(settings.model_dump())):
        assert SECRET not in shown
        assert f"redis://:{MASK}@redis:6379/0" in shown
    assert settings.url.get_secret_value() == f"redis://:{SECRET}@redis:6379/0"
    assert json.loads(settings.model_dump_json()) == {"url": "redis://:***@redis:6379/0", "other": None}


def test_secret_url_validates_from_json_and_compares_by_value() -> None:
    a = _Settings.model_validate_json(json.dumps({"url": "rtsp://u:p@cam/x"}))
    b = _Settings(url=SecretUrl("rtsp://u:p@cam/x"))
    assert a == b
    assert a.url != SecretUrl("rtsp://u:other@cam/x")
    with pytest.raises(ValueError, match="string"):
        _Settings(url=5)


def test_secret_url_schema_is_write_only() -> None:
    schema = _Settings.model_json_schema()["properties"]["url"]
    assert schema["writeOnly"] is True
