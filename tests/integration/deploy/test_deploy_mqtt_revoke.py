"""Revoking a stolen edge box (issue 14): ``mqtt_auth.py --revoke cam1`` and a broker restart.

After the one step, every MQTT user of cam1 (its detector, its tracker and their health checks) is refused
with the password it had, a connection it held is gone and does not come back, and a later run of the
generator keeps the camera revoked; the other camera and the campus services keep working, reid's
persistent session included.
"""

from __future__ import annotations

import asyncio
import subprocess
import sys
import uuid
from collections.abc import Iterator

import pytest

from tests.integration.deploy.conftest import CAMERAS, REPO, DeployedMosquitto, mqtt_auth
from tests.support.mqtt_client import MqttTestError, TestClient

pytestmark = pytest.mark.integration

ARRIVE_S = 10.0
REVOKED = ("detector-cam1", "tracker-cam1", "health-detector-cam1", "health-tracker-cam1")
KEPT = ("detector-cam2", "tracker-cam2", "reid", "ingest", "ingest-consumer", "config-api", "health-reid")


@pytest.fixture
def broker() -> Iterator[DeployedMosquitto]:
    """A broker of its own: the test rewrites its auth files."""
    server = DeployedMosquitto(f"t-{uuid.uuid4().hex[:8]}/campus/v1")
    try:
        server.start()
        yield server
    finally:
        server.stop()


def client(
    broker: DeployedMosquitto, user: str, password: str, *, clean_start: bool = True, expiry_s: int = 0
) -> TestClient:
    return TestClient(
        "127.0.0.1",
        broker.port,
        username=user,
        password=password,
        v5=True,
        tls_context=broker.tls(),
        timeout=ARRIVE_S,
        client_id=mqtt_auth.client_id(user),
        clean_start=clean_start,
        session_expiry_s=expiry_s,
    )


def revoke(broker: DeployedMosquitto, camera: str) -> str:
    """The documented step, as an operator runs it: the generator's command line (the cameras are read
    from the existing mqtt_dynsec)."""
    result = subprocess.run(
        [
            sys.executable,
            str(REPO / "deploy" / "mosquitto" / "mqtt_auth.py"),
            "--out",
            str(broker.secrets),
            "--topic-root",
            broker.topic_root,
            "--revoke",
            camera,
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


async def test_a_revoked_camera_is_refused_and_the_others_keep_working(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    handoffs = f"{root}/cameras/+/handoffs"  # reid's filter; each camera writes only its own
    passwords = {user: broker.password(user) for user in (*REVOKED, *KEPT)}
    async with client(broker, "reid", passwords["reid"], clean_start=False, expiry_s=600) as reid:
        await reid.subscribe(f"$share/reid/{handoffs}", qos=1)
    async with client(broker, "tracker-cam1", passwords["tracker-cam1"]) as stolen:
        await stolen.publish(f"{root}/cameras/cam1/handoffs", b"before-revocation", qos=1)

        output = revoke(broker, "cam1")
        assert "revoked cameras (users disabled): cam1" in output
        broker.reload()  # docker compose restart mosquitto
        async with asyncio.timeout(ARRIVE_S):
            await stolen.disconnected.wait()  # the stolen box's live connection is gone

    for user in REVOKED:
        with pytest.raises(MqttTestError, match="refused"):
            async with client(broker, user, passwords[user]):
                pass
        assert not mqtt_auth.password_file(broker.secrets, user).exists(), user
    for user in KEPT:
        if user != "reid":  # reid below, on its persistent session (a clean start would end it)
            async with client(broker, user, passwords[user]):
                pass
    # reid's persistent session survived the restart (the handoff queued before it is delivered), and the
    # other camera's handoffs reach reid. reid subscribes again on connecting, as MqttBus does on every
    # connect (Mosquitto before 2.0.12 does not restore $share subscriptions from its persistence file).
    async with client(broker, "reid", passwords["reid"], clean_start=False, expiry_s=600) as reid:
        await reid.subscribe(f"$share/reid/{handoffs}", qos=1)
        async with asyncio.timeout(ARRIVE_S):
            assert (await anext(reid.messages)).payload == b"before-revocation"
        async with client(broker, "tracker-cam2", passwords["tracker-cam2"]) as tracker2:
            await tracker2.publish(f"{root}/cameras/cam2/handoffs", b"after-revocation", qos=1)
        async with asyncio.timeout(ARRIVE_S):
            assert (await anext(reid.messages)).payload == b"after-revocation"

    # the revocation is recorded: a later run (say, adding a camera) keeps cam1 out
    mqtt_auth.generate(broker.secrets, [*CAMERAS, "cam3"], topic_root=root)
    assert mqtt_auth.read_revoked(broker.secrets) == ("cam1",)
    broker.reload()
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, "tracker-cam1", passwords["tracker-cam1"]):
            pass
    async with client(broker, "tracker-cam3", broker.password("tracker-cam3")):
        pass
