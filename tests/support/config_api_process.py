"""``python -m campus_config_api`` as its own process, for the tests that drive it over HTTP (browser tests,
schemathesis): its environment built from the session's real servers, started, awaited on /healthz and
stopped with SIGTERM (then SIGKILL)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest
from campus_shared.paths import REPO_ROOT

from tests.support.ready import http_ok
from tests.support.servers import Mosquitto, OidcProvider, Redis

START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 15.0


def api_env(
    *,
    instance: str,
    port: int,
    database: Path,
    redis: Redis,
    redis_prefix: str,
    mosquitto: Mosquitto,
    topic_root: str,
    oidc: OidcProvider,
    **extra: str,
) -> dict[str, str]:
    """The API's environment: this process's without any ``CAMPUS_*`` variable, plus the given settings
    (``extra``: further ``CAMPUS_CONFIG_API_*`` names and values)."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("CAMPUS_")}
    return base | {
        "CAMPUS_CONFIG_API_INSTANCE": instance,
        "CAMPUS_CONFIG_API_HTTP_PORT": str(port),
        "CAMPUS_CONFIG_API_DATABASE_URL": f"sqlite+aiosqlite:///{database}",
        "CAMPUS_CONFIG_API_REDIS_URL": redis.url(0),
        "CAMPUS_CONFIG_API_REDIS_PREFIX": redis_prefix,
        "CAMPUS_CONFIG_API_MQTT__PORT": str(mosquitto.port),
        "CAMPUS_CONFIG_API_MQTT__TOPIC_ROOT": topic_root,
        "CAMPUS_CONFIG_API_OIDC__ISSUER": oidc.issuer,
        "CAMPUS_CONFIG_API_OIDC__AUDIENCE": oidc.audience,
        **extra,
    }


@dataclass
class ApiProcess:
    """A running API: its base URL, and after the ``with`` block its exit code (None while it runs)."""

    base: str
    log: Path
    exit_code: int | None = None


@contextmanager
def config_api(
    env: dict[str, str], log: Path, start_timeout_s: float = START_TIMEOUT_S
) -> Iterator[ApiProcess]:
    """Run the API with ``env`` (its output to ``log``) until the block ends; fail the test naming the log's
    end if it does not serve /healthz or ends on its own. SIGTERM at the end; SIGKILL (exit code -9) if it
    has not stopped within ``STOP_TIMEOUT_S``."""
    api = ApiProcess(f"http://127.0.0.1:{env['CAMPUS_CONFIG_API_HTTP_PORT']}", log)
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "campus_config_api"],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=REPO_ROOT,
        )

    def running() -> None:
        if proc.poll() is not None:
            pytest.fail(f"the config API ended ({proc.returncode}):\n{log.read_text()[-3000:]}")

    try:
        http_ok(f"{api.base}/healthz", timeout_s=start_timeout_s, alive=running, what="the config API")
        yield api
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            api.exit_code = proc.wait(STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            api.exit_code = proc.wait()
