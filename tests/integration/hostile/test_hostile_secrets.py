"""Secrets in output (issue 14, attack 8): no service prints a password, token or credential-bearing URL,
neither in ``--check-config`` nor in its log; a URL is shown with its password replaced by ``***``.

Before the fix, reid's and ingest's ``--check-config`` printed the Redis password (``redis_url`` was a plain
string) and the detector printed its source's RTSP credentials in ``--check-config`` and in the error it
logged when the source could not be opened. Each service runs here as its own process
(``python -m campus_<svc>``), the detector against the session's Mosquitto.
"""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from tests.integration.faults.procs import MODULES, START_S, Processes, service_env
from tests.support.eventually import eventually
from tests.support.servers import Mosquitto, free_port

pytestmark = pytest.mark.integration

#: The secrets planted in the settings: none of them may appear in any output.
REDIS_PW = "redis-Pw-7d1c0b"
MQTT_PW = "mqtt-Pw-51aa9e"
INFLUX_TOKEN = "influx-Token-9f3e21"
DB_PW = "db-Pw-0c77d2"
RTSP_PW = "rtsp-Pw-e40f18"
SECRETS = (REDIS_PW, MQTT_PW, INFLUX_TOKEN, DB_PW, RTSP_PW)

#: Each service's secret-bearing settings (names without the prefix) and the masked URLs its
#: ``--check-config`` must show instead (so the test sees the setting is printed, only hidden).
CASES: dict[str, tuple[dict[str, str], tuple[str, ...]]] = {
    "reid": (
        {"REDIS_URL": f"redis://:{REDIS_PW}@127.0.0.1:6379/0", "MQTT__PASSWORD": MQTT_PW},
        ("redis://:***@127.0.0.1:6379/0",),
    ),
    "ingest": (
        {
            "REDIS__URL": f"redis://campus:{REDIS_PW}@127.0.0.1:6379/0",
            "INFLUX__URL": f"http://campus:{DB_PW}@127.0.0.1:8086",
            "INFLUX__TOKEN": INFLUX_TOKEN,
            "MQTT__PASSWORD": MQTT_PW,
        },
        ("redis://campus:***@127.0.0.1:6379/0", "http://campus:***@127.0.0.1:8086"),
    ),
    "detector": (
        {"SOURCE": f"rtsp://admin:{RTSP_PW}@10.0.0.5:554/stream1", "MQTT__PASSWORD": MQTT_PW},
        ("rtsp://admin:***@10.0.0.5:554/stream1",),
    ),
    "config-api": (
        {
            "DATABASE_URL": f"postgresql+asyncpg://campus:{DB_PW}@127.0.0.1:5432/campus",
            "REDIS_URL": f"redis://:{REDIS_PW}@127.0.0.1:6379/0",
            "MQTT__PASSWORD": MQTT_PW,
            "OIDC__ISSUER": "https://sso.example.edu/realms/campus",
        },
        ("postgresql+asyncpg://campus:***@127.0.0.1:5432/campus", "redis://:***@127.0.0.1:6379/0"),
    ),
}


def _leaked(text: str) -> list[str]:
    return [secret for secret in SECRETS if secret in text]


@pytest.mark.parametrize("service", sorted(CASES))
def test_check_config_shows_no_secret(service: str, mosquitto: Mosquitto, tmp_path: Path) -> None:
    settings, masked = CASES[service]
    env = service_env(service, port=mosquitto.port, topic_root="t/campus/v1", instance="chk", **settings)
    done = subprocess.run(
        [sys.executable, "-m", MODULES[service], "--check-config"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=START_S,
        check=False,
    )
    output = done.stdout + done.stderr
    assert not _leaked(output), f"{service} --check-config printed {_leaked(output)}:\n{output}"
    for url in masked:
        assert url in done.stdout, f"{service} --check-config does not show {url}:\n{output}"
    assert "**********" in done.stdout  # the MQTT password (and the InfluxDB token) as SecretStr


def test_detector_error_log_masks_the_source_password(mosquitto: Mosquitto, tmp_path: Path) -> None:
    """A live source that cannot be opened (nothing listens on its port): the detector logs the error and
    ends, naming the source with its password masked."""
    closed_port = free_port()
    source = f"rtsp://admin:{RTSP_PW}@127.0.0.1:{closed_port}/stream1"
    processes = Processes(tmp_path)
    instance = f"det-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "detector",
        port=mosquitto.port,
        topic_root=f"t-{uuid.uuid4().hex[:8]}/campus/v1",
        instance=instance,
        SOURCE=source,
        INTRA_OP_THREADS="1",
    )
    proc = processes.start("detector", env, instance)
    try:
        eventually(lambda: proc.returncode is not None, what="the detector ends", timeout_s=START_S)
    finally:
        processes.stop_all()
    log = proc.log_path.read_text(errors="replace")
    assert proc.returncode != 0, log
    assert not _leaked(log), f"the detector's log holds {_leaked(log)}:\n{log}"
    assert f"rtsp://admin:***@127.0.0.1:{closed_port}/stream1" in log, log
