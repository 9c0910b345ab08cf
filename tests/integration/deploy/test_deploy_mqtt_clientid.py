"""Client ids bound to identities on the production Mosquitto setup (issue 14, attack 1).

A stolen edge box holds its camera's credentials. Before the binding, connecting with them under reid's
public client id and ``clean_start=False`` inherited reid's persistent session (its ``$share`` subscription
and the handoffs queued in it) and disconnected the real reid. Every user may now connect only with its own
client id (``mqtt_auth.client_id``: the user name), which the broker enforces (the dynamic security plugin's
per-client ``clientid``), so the takeover is refused at CONNECT and the real session is untouched.
"""

from __future__ import annotations

import asyncio
import contextlib

import pytest

from tests.integration.deploy.conftest import DeployedMosquitto
from tests.support.mqtt_client import MqttTestError, TestClient

pytestmark = pytest.mark.integration

#: Seconds to wait for a message or a CONNACK (a generous bound, not a speed requirement).
ARRIVE_S = 10.0
#: Seconds a kicked client gets to notice its disconnection after the attacker's attempt was answered.
KICK_GRACE_S = 1.0
#: The attacker: a camera's tracker (the credentials on a stolen edge box).
ATTACKER = "tracker-cam1"


def client(
    broker: DeployedMosquitto,
    user: str,
    client_id: str,
    *,
    clean_start: bool = True,
    session_expiry_s: int = 0,
) -> TestClient:
    return TestClient(
        "127.0.0.1",
        broker.port,
        username=user,
        password=broker.password(user),
        v5=True,
        tls_context=broker.tls(),
        timeout=ARRIVE_S,
        client_id=client_id,
        clean_start=clean_start,
        session_expiry_s=session_expiry_s,
    )


async def test_a_camera_cannot_take_over_reids_persistent_session(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    handoffs = f"{root}/cameras/cam1/handoffs"
    # reid's persistent session with its shared subscription, then reid goes away (a restart)
    async with client(broker, "reid", "reid", clean_start=False, session_expiry_s=600) as reid:
        await reid.subscribe(f"$share/reid/{root}/cameras/+/handoffs", qos=1)
    async with client(broker, ATTACKER, "tracker-cam1") as tracker:
        await tracker.publish(handoffs, b"queued-while-reid-restarts", qos=1)
    # the stolen box asks for reid's session: refused at CONNECT
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, ATTACKER, "reid", clean_start=False, session_expiry_s=600):
            pass
    # ... and with a clean start (which would wipe the queued handoffs): refused as well
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, ATTACKER, "reid", clean_start=True):
            pass
    # the real reid comes back to its session: the queued handoff is still there
    async with client(broker, "reid", "reid", clean_start=False, session_expiry_s=600) as reid:
        async with asyncio.timeout(ARRIVE_S):
            message = await anext(reid.messages)
        assert (message.topic, message.payload) == (handoffs, b"queued-while-reid-restarts")
    async with client(broker, "reid", "reid", clean_start=True):
        pass  # end the session


async def test_a_camera_cannot_kick_a_connected_consumer(broker: DeployedMosquitto) -> None:
    root = broker.topic_root
    tracks = f"{root}/cameras/cam1/tracks"
    async with client(broker, "ingest-consumer", "ingest-consumer") as ingest:
        await ingest.subscribe(f"$share/ingest/{root}/cameras/+/tracks", qos=1)
        with pytest.raises(MqttTestError, match="refused"):
            async with client(broker, ATTACKER, "ingest-consumer"):
                pass
        await asyncio.sleep(0)  # let a pending disconnection callback run
        async with client(broker, ATTACKER, "tracker-cam1") as tracker:
            await tracker.publish(tracks, b"after-the-attempt", qos=1)
        async with asyncio.timeout(ARRIVE_S):
            message = await anext(ingest.messages)
        assert message.payload == b"after-the-attempt"
        assert not ingest.disconnected.is_set(), "the consumer was disconnected by the attempt"


@pytest.mark.parametrize(
    ("user", "foreign_id"),
    [
        ("detector-cam1", "config-api"),
        ("detector-cam1", "tracker-cam1"),
        ("tracker-cam2", "tracker-cam1"),
        ("reid", "ingest"),
        ("health-reid", "reid"),
        ("ingest", "ingest-consumer"),
    ],
)
async def test_every_user_connects_only_with_its_own_client_id(
    broker: DeployedMosquitto, user: str, foreign_id: str
) -> None:
    async with client(broker, user, user):
        pass
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, user, foreign_id):
            pass
    # an empty client id (the broker would assign one) is refused too: there is no anonymous identity
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, user, ""):
            pass


async def test_no_user_can_change_the_bindings_at_run_time(broker: DeployedMosquitto) -> None:
    """The dynamic security plugin's $CONTROL API is closed: no user (not even config-api, which may
    publish commands) can create a client or give itself another client id while the broker runs."""
    command = (
        b'{"commands": [{"command": "createClient", "username": "intruder", "password": "pw"},'
        b' {"command": "setClientId", "username": "tracker-cam1", "clientid": "reid"}]}'
    )
    for user in ("tracker-cam1", "config-api"):
        async with client(broker, user, user) as admin:
            with contextlib.suppress(MqttTestError):  # refused with a PUBACK reason code, or silently
                await admin.publish("$CONTROL/dynamic-security/v1", command, qos=1)
    with pytest.raises(MqttTestError, match="refused"):
        async with TestClient(
            "127.0.0.1",
            broker.port,
            username="intruder",
            password="pw",
            v5=True,
            tls_context=broker.tls(),
            timeout=ARRIVE_S,
            client_id="intruder",
        ):
            pass
    with pytest.raises(MqttTestError, match="refused"):
        async with client(broker, ATTACKER, "reid"):
            pass
