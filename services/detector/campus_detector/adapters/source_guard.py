"""Where a camera config's ``source`` may lead the detector, checked on the box before it opens anything.

The config API already refuses sources outside the allow-list (``campus_shared.sources``); the box checks
again with what only it knows:

- a file is looked up under its media folder (``media_dir``), after resolving symbolic links, and must stay
  inside it; without a media folder a config cannot name a file;
- a stream's host is resolved, and every address must not be loopback, link-local, unspecified, multicast
  or one of the box's own addresses (unless ``allow_local_sources``: tests and demos on one machine);
- the stream's credentials come from the box: the config names a secret (``source_secret``), read from
  ``source_secrets_dir/<name>`` (``user:password``) and put into the URL only here, never logged.

The box's own ``source`` setting (``CAMPUS_DETECTOR_SOURCE``) is the operator's and is opened as given.
A name is resolved once here and again by FFmpeg when it connects: a name that changes its answer in
between (DNS rebinding) is not caught; docs/SECURITY.md says so.
"""

from __future__ import annotations

import socket
import urllib.parse
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campus_shared.config import CameraConfig
from campus_shared.errors import ConfigError
from campus_shared.redaction import mask_url
from campus_shared.sources import address_problem, source_kind, source_problem

from campus_detector.settings import DetectorServiceSettings

#: Default ports of the stream schemes (for name resolution only).
DEFAULT_PORTS = {"rtsp": 554, "rtsps": 322, "http": 80, "https": 443}

Resolver = Callable[[str, int], Iterable[str]]


class SourceRefusedError(ConfigError):
    """A camera config's source is not one this box may open (the reason says why, without credentials)."""


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """What to open (``target``, which may hold credentials) and how to name it in logs (``shown``)."""

    target: str
    shown: str


def resolve_addresses(host: str, port: int) -> list[str]:
    """Every address ``host`` resolves to (TCP)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise SourceRefusedError(f"the source host {host!r} does not resolve: {exc}") from exc
    return sorted({str(info[4][0]) for info in infos})


def own_addresses() -> frozenset[str]:
    """The addresses the box's own names resolve to (its host name and fully qualified name)."""
    out: set[str] = set()
    for name in {socket.gethostname(), socket.getfqdn()}:
        try:
            out.update(str(info[4][0]) for info in socket.getaddrinfo(name, None))
        except OSError:
            continue
    return frozenset(out)


def _with_credentials(url: str, credentials: str) -> str:
    parts = urllib.parse.urlsplit(url)
    user, _, password = credentials.partition(":")
    userinfo = urllib.parse.quote(user, safe="")
    if password:
        userinfo += ":" + urllib.parse.quote(password, safe="")
    return urllib.parse.urlunsplit(parts._replace(netloc=f"{userinfo}@{parts.netloc}"))


def _secret(settings: DetectorServiceSettings, name: str) -> str:
    folder = settings.source_secrets_dir
    if folder is None:
        raise SourceRefusedError(
            f"the config names the source secret {name!r} but the box has no source secrets folder "
            "(CAMPUS_DETECTOR_SOURCE_SECRETS_DIR)"
        )
    try:
        value = (folder / name).read_text(encoding="utf-8").strip()
    except OSError as exc:
        raise SourceRefusedError(
            f"the source secret {name!r} is not in {folder} ({type(exc).__name__})"
        ) from exc
    if not value:
        raise SourceRefusedError(f"the source secret {name!r} in {folder} is empty")
    return value


def _check_host(
    url: str, settings: DetectorServiceSettings, resolve: Resolver, own: Callable[[], Any]
) -> None:
    parts = urllib.parse.urlsplit(url)
    host = parts.hostname or ""
    port = parts.port or DEFAULT_PORTS.get(parts.scheme.lower(), 0)
    if settings.allow_local_sources:
        return
    addresses = list(resolve(host, port))
    if not addresses:
        raise SourceRefusedError(f"the source host {host!r} resolves to no address")
    mine: frozenset[str] = own()
    for address in addresses:
        problem = address_problem(address)
        if problem is None and address in mine:
            problem = f"{address} is one of the box's own addresses"
        if problem is not None:
            raise SourceRefusedError(f"the source host {host!r} resolves to {problem}")


def resolve_source(
    config: CameraConfig,
    settings: DetectorServiceSettings,
    resolve: Resolver = resolve_addresses,
    own: Callable[[], frozenset[str]] = own_addresses,
) -> SourceSpec:
    """The source the detector opens for ``config`` on this box.

    Raises:
        SourceRefusedError: the config's source is not one this box may open (or there is none).
    """
    if settings.source:
        value = settings.source.get_secret_value()
        return SourceSpec(value, f"{mask_url(value)} (the box's source setting)")
    source = config.source
    problem = source_problem(source)
    if problem is not None:  # a config file on the box is not checked by the API
        raise SourceRefusedError(f"source refused: {problem}")
    kind = source_kind(source)
    if kind == "none":
        raise SourceRefusedError("no video source: set CAMPUS_DETECTOR_SOURCE or the camera config's source")
    if kind == "device":
        return SourceSpec(source, f"device {source}")
    if kind == "file":
        return _media_file(source, settings.media_dir)
    _check_host(source, settings, resolve, own)
    if config.source_secret is None:
        return SourceSpec(source, source)
    credentials = _secret(settings, config.source_secret)
    return SourceSpec(_with_credentials(source, credentials), f"{source} (secret {config.source_secret})")


def _media_file(source: str, media_dir: Path | None) -> SourceSpec:
    if media_dir is None:
        raise SourceRefusedError(
            f"the config names the file {source!r} but the box has no media folder "
            "(CAMPUS_DETECTOR_MEDIA_DIR)"
        )
    root = media_dir.resolve()
    try:
        path = (root / source).resolve(strict=True)
    except OSError as exc:
        raise SourceRefusedError(f"the media file {source!r} is not in {root}") from exc
    if not path.is_relative_to(root):
        raise SourceRefusedError(f"the media file {source!r} leads out of the media folder {root}")
    return SourceSpec(str(path), str(path))
