"""The config API as a process for the hostile tests (issue 14): ``python -m campus_config_api`` on SQLite,
the session's Mosquitto, Redis and OIDC provider, with an admin client for the tests' requests."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.integration.faults.procs import Processes, ServiceProcess, service_env
from tests.support.ready import http_ok
from tests.support.servers import Mosquitto, OidcProvider, Redis, free_port

START_S = 60.0


@dataclass
class ApiProcess:
    """The running API: its base URL, topic root, process and an HTTP client with an admin token."""

    url: str
    root: str
    proc: ServiceProcess
    http: httpx.Client
    port: int

    def create(self, document: dict[str, Any]) -> dict[str, Any]:
        r = self.http.post("/api/v1/cameras", json=document)
        assert r.status_code == 201, r.text
        body: dict[str, Any] = r.json()
        return body


def api_process(
    tmp: Path,
    mosquitto: Mosquitto,
    redis_server: Redis,
    oidc: OidcProvider,
    processes: Processes,
    **settings: str,
) -> Iterator[ApiProcess]:
    """Start the API (``settings`` are extra ``CAMPUS_CONFIG_API_*`` values without the prefix), wait for
    ``/healthz`` and yield it; the caller's ``processes`` stops it."""
    port = free_port()
    instance = f"api-{uuid.uuid4().hex[:6]}"
    root = f"t-{uuid.uuid4().hex[:8]}/campus/v1"
    env = service_env(
        "config-api",
        port=mosquitto.port,
        topic_root=root,
        instance=instance,
        DATABASE_URL=f"sqlite+aiosqlite:///{tmp / 'config.db'}",
        REDIS_URL=redis_server.url(0),
        REDIS_PREFIX=f"x{instance[-6:]}",
        HTTP_PORT=str(port),
        OIDC__ISSUER=oidc.issuer,
        OIDC__AUDIENCE=oidc.audience,
        WEB_ENABLED="false",
        LOG_LEVEL="WARNING",
        **settings,
    )
    proc = processes.start("config-api", env, instance)
    url = f"http://127.0.0.1:{port}"

    def alive() -> None:
        if not proc.alive:
            pytest.fail(f"the config API ended with {proc.returncode}\n{proc.log_tail()}")

    http_ok(f"{url}/healthz", timeout_s=START_S, alive=alive)
    headers = {"Authorization": f"Bearer {oidc.token('campus-admin')}"}
    with httpx.Client(base_url=url, headers=headers, timeout=30.0) as http:
        yield ApiProcess(url, root, proc, http, port)
