"""Secrets kept out of output: the one URL masker and the secret URL setting type.

A URL setting can carry a password (``redis://:PASSWORD@host``, ``rtsp://user:PASSWORD@camera/stream``,
``postgresql+asyncpg://user:PASSWORD@db/campus``). Every place that shows such a URL (``--check-config``,
logs, error messages, status errors) shows ``mask_url(url)`` instead: the password replaced by ``***``, the
rest (scheme, user, host, port, path) kept, so an operator still sees where the service connects.
``SecretUrl`` is the settings type for such URLs: like pydantic's ``SecretStr`` it gives the real value
only through ``get_secret_value()``, but it prints, logs and serialises itself masked, not as ``*****``.
"""

from __future__ import annotations

import logging
import re
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

from pydantic import GetCoreSchemaHandler, GetJsonSchemaHandler
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema

#: What a hidden password (or query secret) is shown as.
MASK = "***"

#: Query parameters whose values are secrets (compared lower-case, ``-`` and ``_`` ignored).
SECRET_QUERY_KEYS = frozenset(
    {"password", "passwd", "pwd", "pass", "secret", "token", "accesstoken", "apikey", "key", "auth", "sig"}
)

#: ``scheme://userinfo@`` anywhere in a text (the userinfo: no ``/``, ``@`` or white space).
_USERINFO_IN_TEXT = re.compile(r"(?P<scheme>\b[A-Za-z][A-Za-z0-9+.-]*://)(?P<userinfo>[^/@\s'\"]+)@")

#: A URL whose userinfo (``user:...``, up to the last ``@``) holds characters that end a netloc.
_UNENCODED_USERINFO = re.compile(
    r"^(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*://)(?P<userinfo>[^:/@\s]*:.*)@", re.DOTALL
)


def _masked_userinfo(userinfo: str) -> str:
    """``user:***`` for ``user:password``; ``***`` for a lone userinfo (it may be a token, as in
    ``https://TOKEN@host``)."""
    user, sep, _password = userinfo.partition(":")
    return f"{user}:{MASK}" if sep else MASK


def _mask_match(match: re.Match[str]) -> str:
    return f"{match['scheme']}{_masked_userinfo(match['userinfo'])}@"


def _secret_key(key: str) -> bool:
    return key.lower().replace("-", "").replace("_", "") in SECRET_QUERY_KEYS


def mask_url(url: str) -> str:
    """``url`` with the password of its userinfo (and the values of secret query parameters such as
    ``password=``, ``token=``) replaced by ``***``. A string without ``://`` (a file path, a camera index)
    comes back unchanged; one that does not parse as a URL is masked by pattern."""
    if "://" not in url:
        return url
    # ``user:password`` up to the last "@": also right for a password with an unencoded "/", "?", "#" or
    # "@", which would end a parser's netloc early and leave part of the password in the path
    shown = _UNENCODED_USERINFO.sub(_mask_match, url)
    try:
        parts = urlsplit(shown)
    except ValueError:  # e.g. an unbalanced IPv6 bracket: fall back to the text rule
        return mask_urls_in(shown)
    if "@" in parts.netloc:  # a lone userinfo (no ":"), maybe a token
        userinfo, _, host = parts.netloc.rpartition("@")
        shown = shown.replace(parts.netloc, f"{_masked_userinfo(userinfo)}@{host}", 1)
    if parts.query:
        pairs = parse_qsl(parts.query, keep_blank_values=True)
        if any(_secret_key(k) for k, _ in pairs):
            query = urlencode([(k, MASK if _secret_key(k) else v) for k, v in pairs], safe="*")
            shown = shown.replace(f"?{parts.query}", f"?{query}", 1)
    return shown


def mask_urls_in(text: str) -> str:
    """``text`` (a log line, an exception's message) with the password of every ``scheme://user:pw@`` in
    it replaced by ``***``."""
    return _USERINFO_IN_TEXT.sub(_mask_match, text)


class SecretUrl:
    """A URL setting that may hold a password: ``str()``, ``repr()`` and JSON show it masked
    (``mask_url``); ``get_secret_value()`` gives the real URL to the one adapter that connects with it.

    Validated from a string (an environment variable, a JSON settings value); compares by value.
    """

    __slots__ = ("_url",)

    def __init__(self, url: str) -> None:
        self._url = url

    def get_secret_value(self) -> str:
        """The URL with its password (only for the client that connects)."""
        return self._url

    def __str__(self) -> str:
        return mask_url(self._url)

    def __repr__(self) -> str:
        return f"SecretUrl({mask_url(self._url)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SecretUrl) and other._url == self._url

    def __hash__(self) -> int:
        return hash(self._url)

    def __len__(self) -> int:
        return len(self._url)

    @classmethod
    def __get_pydantic_core_schema__(
        cls, source: type[Any], handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        from_str = core_schema.no_info_after_validator_function(cls, core_schema.str_schema())
        return core_schema.json_or_python_schema(
            json_schema=from_str,
            python_schema=core_schema.union_schema([core_schema.is_instance_schema(cls), from_str]),
            serialization=core_schema.plain_serializer_function_ser_schema(
                _serialize, info_arg=True, when_used="always"
            ),
        )

    @classmethod
    def __get_pydantic_json_schema__(
        cls, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        return {"type": "string", "format": "uri", "writeOnly": True}


def _serialize(value: SecretUrl, info: core_schema.SerializationInfo) -> str | SecretUrl:
    """JSON: the masked URL (never the password); Python mode: the object itself, as ``SecretStr`` does."""
    return str(value) if info.mode == "json" else value


class MaskingFormatter(logging.Formatter):
    """A log formatter whose every line (message, arguments, traceback) goes through ``mask_urls_in``: a
    URL with a password that reaches a log anyway (inside a library's exception text, say) is masked."""

    def format(self, record: logging.LogRecord) -> str:
        return mask_urls_in(super().format(record))
