"""The HTTP/1.1 protocol the API is served with: uvicorn's h11 protocol with the limits uvicorn lacks.

uvicorn's default ``httptools`` protocol takes a request head of any size (an 8 MB header was accepted,
and four unauthenticated sockets sending endless headers grew the process by 124 MB) and has no setting
for it. h11 bounds the head (``h11_max_incomplete_event_size``), but neither protocol bounds the *time* a
client takes to send it (uvicorn's ``timeout_keep_alive`` runs only between requests), nor the number of
open connections. So the API runs h11 with three guards of its own:

- a request head (request line and headers) larger than ``max_head_bytes`` is answered ``431`` and the
  connection closed: checked on every read, since h11 checks its limit only while a head is incomplete
  (a larger head arriving in one read passed it), and uvicorn answers h11's refusal with a plain ``400``;
- a head not complete within ``head_timeout_s`` of the connection opening, or of its first byte on a
  kept-alive connection, is answered ``408`` (``Connection: close``) and the connection closed; a
  connection that sends nothing is closed;
- a connection beyond ``max_connections`` is closed at once.

The number of headers is bounded in the ASGI app (``campus_config_api.http.HeaderCountLimit``).
Each refusal is counted (``HttpLimitStats``, on the service's status) and logged at most once a minute.
"""

from __future__ import annotations

import asyncio
import logging
import re
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

log = logging.getLogger(__name__)

#: Seconds between two log lines about refused connections (each refusal is counted).
LOG_EVERY_S = 60.0

#: The end of a request head (h11 also takes bare LF line ends).
_HEAD_END = re.compile(rb"\n\r?\n")
_TIMEOUT_408 = b"HTTP/1.1 408 Request Timeout\r\ncontent-length: 0\r\nconnection: close\r\n\r\n"
_TOO_LARGE_BODY = b"request header fields too large"
_TOO_LARGE_431 = (
    b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-type: text/plain; charset=utf-8\r\n"
    b"content-length: %d\r\nconnection: close\r\n\r\n%s" % (len(_TOO_LARGE_BODY), _TOO_LARGE_BODY)
)


@dataclass(frozen=True, slots=True)
class HttpLimits:
    """What one client may hold of the server (see the module docstring).

    Attributes:
        max_head_bytes: largest request line plus headers, bytes.
        head_timeout_s: time to send a complete request head, seconds.
        max_connections: open connections at a time.
    """

    max_head_bytes: int
    head_timeout_s: float
    max_connections: int


@dataclass
class HttpLimitStats:
    """Refusals since start (for the status); ``note`` logs a summary at most every ``LOG_EVERY_S``."""

    heads_too_large: int = 0
    head_timeouts: int = 0
    connections_refused: int = 0
    _logged_at: float = field(default=-LOG_EVERY_S, repr=False)

    def note(self, what: str) -> None:
        now = time.monotonic()
        if now - self._logged_at >= LOG_EVERY_S:
            self._logged_at = now
            log.warning(
                "HTTP limits: %s (since start: %d heads too large, %d head timeouts, %d connections refused)",
                what,
                self.heads_too_large,
                self.head_timeouts,
                self.connections_refused,
            )

    def as_stats(self) -> dict[str, float]:
        return {
            "http_heads_too_large": float(self.heads_too_large),
            "http_head_timeouts": float(self.head_timeouts),
            "http_connections_refused": float(self.connections_refused),
        }


class LimitedH11Protocol(H11Protocol):
    """``H11Protocol`` with the head timeout, a 431 answer and the connection limit (``limited_h11``)."""

    limits: ClassVar[HttpLimits]
    stats: ClassVar[HttpLimitStats]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._head_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        if len(self.connections) > self.limits.max_connections:
            self.stats.connections_refused += 1
            self.stats.note(f"more than {self.limits.max_connections} connections; one closed")
            transport.close()
            return
        self._arm()  # the first request's head is due from now (a silent client is closed too)

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self.conn.their_state is h11.IDLE and self._head_too_large(data):
            self._refuse_head()
            return
        super().data_received(data)
        self._watch_head()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._watch_head()

    def send_400_response(self, msg: str) -> None:
        """h11 refused the request; a head over the limit (h11's own check) gets its own status, 431."""
        if len(self.conn.trailing_data[0]) > self.limits.max_head_bytes:
            self._refuse_head()
            return
        self._disarm()
        super().send_400_response(msg)

    def _head_too_large(self, data: bytes) -> bool:
        """True when the head being received cannot end within ``max_head_bytes``. h11 checks its limit
        only on a head still incomplete, so a larger head arriving in one read would pass it."""
        limit = self.limits.max_head_bytes
        buffered = self.conn.trailing_data[0]
        if len(buffered) + len(data) <= limit:
            return False
        pending = buffered + data
        return _HEAD_END.search(pending, 0, limit + 4) is None

    def _refuse_head(self) -> None:
        self._disarm()
        self.stats.heads_too_large += 1
        self.stats.note(f"a request head of more than {self.limits.max_head_bytes} bytes")
        self.transport.write(_TOO_LARGE_431)
        self.transport.close()

    def _watch_head(self) -> None:
        """Armed while a request head is due: from the connection's start, and from the first byte of each
        further request (between requests, idle, uvicorn's keep-alive timer applies); off once it is in."""
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            self._disarm()
        elif self.conn.trailing_data[0] and self._head_timer is None:
            self._arm()

    def _arm(self) -> None:
        self._disarm()
        self._head_timer = self.loop.call_later(self.limits.head_timeout_s, self._head_timed_out)

    def _disarm(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        self.stats.head_timeouts += 1
        self.stats.note(f"a request head not complete within {self.limits.head_timeout_s:g} s")
        if self.conn.trailing_data[0]:
            self.transport.write(_TIMEOUT_408)
        self.transport.close()


def limited_h11(limits: HttpLimits, stats: HttpLimitStats) -> type[LimitedH11Protocol]:
    """The protocol class to give ``uvicorn.Config(http=...)`` (uvicorn builds one per connection)."""
    return type("LimitedH11", (LimitedH11Protocol,), {"limits": limits, "stats": stats})
