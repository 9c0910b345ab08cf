"""What a camera config's ``source`` may be: the allow-list shared by the config API and the detector.

A source is one of:

- ``""``: none in the config (the box's own ``CAMPUS_DETECTOR_SOURCE`` setting names it);
- a device index (``"0"`` .. ``"63"``);
- an ``rtsp``, ``rtsps``, ``http`` or ``https`` URL without credentials (they go by the name of a secret
  the box holds, ``source_secret``) whose host is not the box itself (loopback, ``localhost``),
  link-local (cloud metadata), unspecified or multicast;
- a relative path of a file under the box's media folder (``pets09/vtest.avi``): plain segments only, so
  no ``..``, no absolute path, no ffmpeg protocol prefix (``concat:``, ``subfile,,...:``, ``file:``).

A host name is only checked here as text; the detector resolves it and checks every address again
(``address_problem``) before it opens the stream, since a name can point anywhere. Pure functions, no I/O.
"""

from __future__ import annotations

import ipaddress
import re
import urllib.parse
from typing import Literal

from campus_shared.bounds import MAX_DEVICE_INDEX, SOURCE_MAX_CHARS

SourceKind = Literal["none", "device", "url", "file"]

#: URL schemes a detector may open.
URL_SCHEMES = frozenset({"rtsp", "rtsps", "http", "https"})
#: One segment of a media file's relative path: starts with a letter or digit (no hidden files, no ``..``).
_SEGMENT_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._ +-]{0,254}$")
_SCHEME_RE = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*):")
#: A host name: DNS labels (letters, digits, hyphens), at least one letter somewhere, so that numeric forms
#: a resolver may read as an address (``2130706433``, ``127.1``, ``0x7f.1``) are not taken as names.
_LABEL_RE = re.compile(r"^[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?$")
#: Query keys that carry credentials in some cameras' URLs.
_CREDENTIAL_KEYS = frozenset(
    {"user", "username", "password", "passwd", "pwd", "pass", "token", "auth", "key"}
)


def source_kind(source: str) -> SourceKind:
    """The kind of an allowed ``source`` (see the module docstring); call ``source_problem`` first."""
    if not source:
        return "none"
    if source.isdigit():
        return "device"
    if "://" in source:
        return "url"
    return "file"


def address_problem(address: str) -> str | None:
    """Why a detector must not connect to the IP ``address`` (``None``: it may)."""
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return f"{address!r} is not an IP address"
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    if ip.is_loopback:
        return f"{ip} is a loopback address (the box itself)"
    if ip.is_link_local:
        return f"{ip} is a link-local address (e.g. a cloud metadata service)"
    if ip.is_unspecified:
        return f"{ip} is the unspecified address (the box itself)"
    if ip.is_multicast:
        return f"{ip} is a multicast address"
    return None


def _host_problem(host: str) -> str | None:
    try:
        ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        pass
    else:
        return address_problem(host)
    name = host.rstrip(".").lower()
    if name == "localhost" or name.endswith(".localhost"):
        return f"{host!r} is the box itself"
    labels = name.split(".")
    if not all(_LABEL_RE.match(label) for label in labels) or len(name) > 253:
        return f"{host[:80]!r} is not a host name"
    if not any(c.isalpha() for c in name) or all(label.isdigit() for label in labels[-1:]):
        return f"{host[:80]!r} is a numeric host that is not an IP address"
    return None


def _url_problem(source: str) -> str | None:
    parts = urllib.parse.urlsplit(source)
    if parts.scheme.lower() not in URL_SCHEMES:
        return f"scheme {parts.scheme[:20]!r} is not allowed; use {', '.join(sorted(URL_SCHEMES))}"
    if "@" in parts.netloc:
        return "credentials are never in the config: store them on the box and name them in source_secret"
    try:
        host, _port = parts.hostname, parts.port
    except ValueError as exc:
        return f"the URL's port is invalid: {exc}"
    if not host:
        return "the URL has no host"
    problem = _host_problem(host)
    if problem is not None:
        return problem
    keys = {k.lower() for k, _ in urllib.parse.parse_qsl(parts.query, keep_blank_values=True)}
    if keys & _CREDENTIAL_KEYS:
        return "credentials are never in the config (a query parameter names one): use source_secret"
    return None


def source_problem(source: str) -> str | None:
    """Why ``source`` cannot be a camera config's source (``None``: it is allowed)."""
    if len(source) > SOURCE_MAX_CHARS:
        return f"at most {SOURCE_MAX_CHARS} characters"
    if any((c.isspace() and c != " ") or ord(c) < 32 or ord(c) == 127 for c in source):
        return "control characters and line breaks are not allowed"
    kind = source_kind(source)
    if kind == "none":
        return None
    if kind == "device":
        return None if int(source) <= MAX_DEVICE_INDEX else f"a device index is 0 to {MAX_DEVICE_INDEX}"
    if kind == "url":
        return _url_problem(source)
    scheme = _SCHEME_RE.match(source)
    if scheme is not None or any(c in source for c in ":,|\\"):
        return (
            "an ffmpeg protocol or a scheme that is not allowed; a file is a relative path under the box's "
            "media folder, a stream an rtsp, rtsps, http or https URL"
        )
    if source.startswith("/"):
        return "a file is a relative path under the box's media folder, not an absolute path"
    if not all(_SEGMENT_RE.match(seg) for seg in source.split("/")):
        return "a file path is plain names separated by '/': no '..', no empty or hidden segments"
    return None
