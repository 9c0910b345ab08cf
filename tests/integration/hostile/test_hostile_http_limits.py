"""HTTP limits (issue 14, attack 9) on the running config API (``python -m campus_config_api``), with
raw sockets and no token: a request head too large or with too many fields is answered 431 (or the
connection closed), a head that never completes is cut off, and four sockets sending endless headers do
not grow the process.

Before the fix (uvicorn's httptools protocol, no limits set) an 8 MB header was accepted and four
unauthenticated sockets sending endless headers raised the API's resident memory from 154 to 278 MB.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.integration.faults.procs import Processes, ServiceProcess
from tests.integration.hostile.api_process import api_process
from tests.support.eventually import eventually
from tests.support.ready import http_ok
from tests.support.servers import Mosquitto, OidcProvider, Redis

pytestmark = pytest.mark.integration

#: The API's head timeout here (short, so the slow-client tests finish soon; production default 10 s).
HEAD_TIMEOUT_S = 1.0
#: The API's head size limit here (the production default).
MAX_HEAD_BYTES = 32_768
#: Seconds a test waits for the server to cut a connection off (a generous cap, not a measured time).
CUT_OFF_WAIT_S = 30.0
#: The memory attack: sockets, and bytes of header lines each one sends (reconnecting when cut off).
ATTACK_SOCKETS, ATTACK_BYTES_PER_SOCKET = 4, 24 * 1024 * 1024
#: Peak resident memory the attack may add to the API process (about 0.05 MB now; 78 MB before the fix).
RSS_GROWTH_BOUND_KB = 16 * 1024


@dataclass(frozen=True)
class Api:
    host: str
    port: int
    proc: ServiceProcess

    def connect(self, timeout_s: float = 10.0) -> socket.socket:
        return socket.create_connection((self.host, self.port), timeout=timeout_s)


@pytest.fixture(scope="module")
def api(
    tmp_path_factory: pytest.TempPathFactory, mosquitto: Mosquitto, redis_server: Redis, oidc: OidcProvider
) -> Iterator[Api]:
    tmp: Path = tmp_path_factory.mktemp("http-limits")
    processes = Processes(tmp)
    try:
        limits = {"HTTP_HEADER_TIMEOUT_S": str(HEAD_TIMEOUT_S)}
        for running in api_process(tmp, mosquitto, redis_server, oidc, processes, **limits):
            yield Api("127.0.0.1", running.port, running.proc)
    finally:
        processes.stop_all()


def _answer(sock: socket.socket) -> bytes:
    """What the server sends until it closes (b"" if it closed or reset without an answer)."""
    chunks = []
    try:
        while chunk := sock.recv(65536):
            chunks.append(chunk)
    except (ConnectionResetError, TimeoutError):
        pass
    return b"".join(chunks)


def _send_head(api: Api, head: bytes) -> bytes:
    """Send one request head and return the answer (b"" if the connection was closed or reset first)."""
    with api.connect() as sock:
        with contextlib.suppress(BrokenPipeError, ConnectionResetError):
            sock.sendall(head)
        return _answer(sock)


def _status(answer: bytes) -> int | None:
    if not answer.startswith(b"HTTP/1.1 "):
        return None
    return int(answer.split(b" ", 2)[1])


def test_a_head_over_the_limit_is_answered_431(api: Api) -> None:
    head = b"GET /healthz HTTP/1.1\r\nHost: api\r\nX-Big: " + b"a" * (2 * MAX_HEAD_BYTES) + b"\r\n\r\n"
    answer = _send_head(api, head)
    assert _status(answer) == 431, answer[:200]
    assert api.proc.alive


def test_an_8_mb_header_is_refused(api: Api) -> None:
    head = b"GET /healthz HTTP/1.1\r\nHost: api\r\nX-Big: " + b"a" * (8 * 1024 * 1024) + b"\r\n\r\n"
    answer = _send_head(api, head)
    # 431, or the connection closed (reset) while the rest was still being sent: never an answer to it
    assert _status(answer) in (431, None), answer[:200]
    assert api.proc.alive
    http_ok(f"http://{api.host}:{api.port}/healthz", timeout_s=10.0, what="the API after the attack")


def test_too_many_header_fields_are_answered_431(api: Api) -> None:
    fields = b"".join(b"X-F%d: v\r\n" % i for i in range(150))
    answer = _send_head(api, b"GET /healthz HTTP/1.1\r\nHost: api\r\n" + fields + b"\r\n")
    assert _status(answer) == 431, answer[:200]
    assert b"100 header fields" in answer
    ok = _send_head(api, b"GET /healthz HTTP/1.1\r\nHost: api\r\nX-F: v\r\nConnection: close\r\n\r\n")
    assert _status(ok) == 200, ok[:200]  # a normal request still is answered


def test_a_head_sent_slowly_is_cut_off(api: Api) -> None:
    """One header line every 0.2 s, for ever: the server answers 408 and closes (a cap, not a timing)."""
    closed = threading.Event()
    answer: list[bytes] = []
    with api.connect() as sock:
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: api\r\n")
        sock.settimeout(0.2)

        def cut_off() -> bool:
            try:
                sock.sendall(b"X-Slow: v\r\n")
                data = sock.recv(65536)
            except TimeoutError:
                return False
            except (BrokenPipeError, ConnectionResetError):
                closed.set()
                return True
            answer.append(data)
            return not data or data.startswith(b"HTTP/1.1 408")

        eventually(
            cut_off, what="the server cuts the slow head off", timeout_s=CUT_OFF_WAIT_S, interval_s=0.0
        )
    assert closed.is_set() or _status(b"".join(answer)) in (408, None), answer


def test_a_silent_connection_is_closed(api: Api) -> None:
    """A client that connects and sends nothing: the server closes (a recv timeout here fails the test)."""
    with api.connect(timeout_s=CUT_OFF_WAIT_S) as sock:
        try:
            data = sock.recv(1)
        except ConnectionResetError:
            data = b""
        assert data == b""


def _peak_rss_kb(pid: int) -> int:
    """The process's peak resident memory so far (``VmHWM``), kB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise AssertionError(f"no VmHWM for {pid}")


def test_four_sockets_sending_endless_headers_do_not_grow_the_process(api: Api) -> None:
    assert api.proc.process is not None
    pid = api.proc.process.pid
    for _ in range(5):  # warm the request path up, so its first allocations are in the baseline
        _send_head(api, b"GET /healthz HTTP/1.1\r\nHost: api\r\nConnection: close\r\n\r\n")
    before = _peak_rss_kb(pid)
    line = b"X-Endless: " + b"e" * 1012 + b"\r\n"
    cut_offs = [0] * ATTACK_SOCKETS

    def attack(index: int) -> None:
        sent = 0
        while sent < ATTACK_BYTES_PER_SOCKET:
            with api.connect() as sock:
                try:
                    sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: api\r\n")
                    while sent < ATTACK_BYTES_PER_SOCKET:
                        sock.sendall(line * 64)
                        sent += len(line) * 64
                except (BrokenPipeError, ConnectionResetError):
                    cut_offs[index] += 1

    threads = [threading.Thread(target=attack, args=(i,), daemon=True) for i in range(ATTACK_SOCKETS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=300.0)
    assert not any(thread.is_alive() for thread in threads), "the attack did not finish"
    grown_kb = _peak_rss_kb(pid) - before
    assert api.proc.alive, api.proc.log_tail()
    assert grown_kb < RSS_GROWTH_BOUND_KB, f"peak RSS grew by {grown_kb} kB under {ATTACK_SOCKETS} sockets"
    assert all(cut_offs), f"connections cut off per socket: {cut_offs}"
    http_ok(f"http://{api.host}:{api.port}/healthz", timeout_s=10.0, what="the API after the attack")
