"""The InfluxDB sink: ``influxdb-client``'s async write service, gzip, behind the small ``Sink`` protocol.

The batch is gzipped here, in a worker thread (zlib releases the GIL), at ``gzip_level`` (default 1), and
sent with ``Content-Encoding: gzip`` through ``WriteService.post_write_async``: the client's own
``enable_gzip`` compresses at level 9 on the event loop, which took ~70 ms per 5000-point batch here.

Errors are sorted by what the writer must do: ``SinkUnavailableError`` (connection refused or lost,
timeout, HTTP 5xx or 429: keep the batch, spool it, retry later) and ``SinkRejectedError`` (any other HTTP
4xx: the data itself is refused; retrying cannot help).
"""

from __future__ import annotations

import asyncio
import zlib
from typing import Protocol

import aiohttp
from campus_shared.redaction import SecretUrl, mask_urls_in
from influxdb_client.client.influxdb_client_async import InfluxDBClientAsync
from influxdb_client.rest import ApiException
from influxdb_client.service.write_service import WriteService
from pydantic import BaseModel, ConfigDict, Field, SecretStr


class SinkError(Exception):
    """Base of the sink's errors."""


class SinkUnavailableError(SinkError):
    """The database cannot take the batch now; keep it and retry."""


class SinkRejectedError(SinkError):
    """The database refused the batch's content (HTTP 4xx other than 429)."""


class Sink(Protocol):
    """Where batches of line protocol go."""

    async def write(self, data: bytes) -> None: ...

    async def close(self) -> None: ...


class InfluxSettings(BaseModel):
    """How to reach InfluxDB 2 (or anything speaking its ``/api/v2/write``). Nested as ``influx``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    url: SecretUrl = Field(SecretUrl("http://127.0.0.1:8086"), description="shown with any password masked")
    token: SecretStr = SecretStr("")
    org: str = "campus"
    bucket: str = "campus"
    timeout_s: float = Field(10.0, gt=0, description="per write request")
    gzip: bool = True
    gzip_level: int = Field(1, ge=1, le=9, description="1 is fastest; line protocol compresses well anyway")


def _gzip(data: bytes, level: int) -> bytes:
    """A gzip member (``wbits=31``) of ``data``."""
    compressor = zlib.compressobj(level, zlib.DEFLATED, 31)
    return compressor.compress(data) + compressor.flush()


class InfluxSink:
    """Writes line-protocol batches with ``InfluxDBClientAsync`` (open it inside the running loop)."""

    def __init__(self, settings: InfluxSettings) -> None:
        self.settings = settings
        self._client = InfluxDBClientAsync(
            url=settings.url.get_secret_value(),
            token=settings.token.get_secret_value(),
            org=settings.org,
            timeout=int(settings.timeout_s * 1000),
            enable_gzip=False,  # compressed by us, off the loop
        )
        self._service = WriteService(self._client.api_client)  # type: ignore[no-untyped-call]

    async def write(self, data: bytes) -> None:
        try:
            async with asyncio.timeout(self.settings.timeout_s + 1.0):
                body = data
                headers: dict[str, str] = {}
                if self.settings.gzip:
                    body = await asyncio.to_thread(_gzip, data, self.settings.gzip_level)
                    headers["content_encoding"] = "gzip"
                await self._service.post_write_async(  # type: ignore[no-untyped-call]
                    org=self.settings.org,
                    bucket=self.settings.bucket,
                    body=body,
                    precision="ns",
                    content_type="text/plain; charset=utf-8",
                    **headers,
                )
        except ApiException as exc:
            status = int(exc.status or 0)
            if status >= 500 or status in (0, 408, 429):
                raise SinkUnavailableError(f"influxdb answered {status}: {exc.reason}") from exc
            raise SinkRejectedError(f"influxdb refused the batch ({status}): {str(exc.body)[:300]}") from exc
        except (aiohttp.ClientError, TimeoutError, OSError) as exc:
            raise SinkUnavailableError(
                f"influxdb not reachable at {self.settings.url}: {mask_urls_in(repr(exc))}"
            ) from exc

    async def close(self) -> None:
        await self._client.close()  # type: ignore[no-untyped-call]
