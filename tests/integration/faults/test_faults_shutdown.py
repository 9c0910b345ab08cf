"""SIGTERM is honoured within a bounded time, whatever the service is stuck on.

The runtime gives the drain ``GRACE_S``, the final status and the disconnect their own short deadlines, and
a watchdog ends the process (naming what did not finish) once the budget is spent, so a stuck worker thread
(the detector's capture thread blocked in a stalled camera read), a paused broker or a blocking call cannot
keep a service alive after SIGTERM. Real Mosquitto, the services as processes.
"""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest
from campus_shared.runtime import EXIT_HUNG, SHUTDOWN_BUDGET_S

from tests.integration.faults import feeds
from tests.integration.faults.cameras import MjpegCamera, StreamPlan
from tests.integration.faults.procs import START_S, Processes, observing, service_env
from tests.support.servers import Mosquitto

pytestmark = pytest.mark.integration

CAMERA = "cam1"
#: The services' drain time in these tests (``GRACE_S``), seconds.
GRACE_S = 3.0
#: What a service may take after SIGTERM in all: the grace time, the runtime's shutdown budget (after which
#: its watchdog ends the process) and room for a busy machine.
STOP_WITHIN_S = GRACE_S + SHUTDOWN_BUDGET_S + 5.0

#: A service whose work sits in a worker thread that never returns (like an inference or capture thread
#: stuck in a native call): cancelling the work does not end the thread, and asyncio.run then waits for it.
STUCK_SERVICE = textwrap.dedent(
    """
    import asyncio, sys, threading
    from pydantic_settings import SettingsConfigDict
    from campus_shared.runtime import ServiceSettings, StatusFields, service_main

    class Settings(ServiceSettings):
        model_config = SettingsConfigDict(
            env_prefix="CAMPUS_STUCK_", env_nested_delimiter="__", extra="forbid", frozen=True
        )

    class Stuck:
        name = "stuck"

        async def run(self, ctx):
            await asyncio.to_thread(threading.Event().wait)

        def status_fields(self):
            return StatusFields()

        async def on_command(self, ctx, command):
            return None

    sys.exit(service_main("stuck", "a service stuck in a thread", Settings, lambda s: Stuck(), argv=[]))
    """
)


def start_script(code: str, env: dict[str, str], log_path: Path) -> subprocess.Popen[bytes]:
    """``python -c code`` with ``env``, its output in ``log_path``."""
    with log_path.open("wb") as log:
        return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=log, stderr=subprocess.STDOUT)


def sigterm_and_wait(process: subprocess.Popen[bytes], within_s: float) -> tuple[int | None, float]:
    """SIGTERM, then wait up to ``within_s``; (exit code or None if still running, seconds waited)."""
    t0 = time.monotonic()
    process.send_signal(signal.SIGTERM)
    try:
        return process.wait(within_s), time.monotonic() - t0
    except subprocess.TimeoutExpired:
        return None, time.monotonic() - t0


async def test_detector_stops_on_sigterm_while_its_camera_stalls(
    mosquitto: Mosquitto,
    topic_prefix: str,
    processes: Processes,
    camera_factory: Callable[[list[StreamPlan]], MjpegCamera],
) -> None:
    # the stream stalls with its connection open: the capture thread sits in OpenCV's read (its own timeout
    # is 30 s), so the drain cannot end the thread
    camera = camera_factory([StreamPlan(frames=10, stall=True)])
    instance = f"det-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "detector",
        port=mosquitto.port,
        topic_root=topic_prefix,
        instance=instance,
        CAMERA_ID=CAMERA,
        SOURCE=camera.url,
        INTRA_OP_THREADS="1",
        GRACE_S=str(GRACE_S),
    )
    detector = processes.start("detector", env, instance)
    async with observing(mosquitto.port, topic_prefix) as obs:
        await obs.until(
            lambda s: (s.stat("detector", instance, "frames_published") or 0) >= 5,
            START_S,
            f"frames before the stall\n{processes.logs()}",
        )
        await obs.until(lambda s: camera.stalled_at is not None, START_S, "the camera stalls")
    await asyncio.sleep(1.0)  # the scenario: SIGTERM comes a while into the stall, the read blocked by then
    assert detector.process is not None
    assert detector.alive, detector.log_tail()
    code, waited = await asyncio.to_thread(sigterm_and_wait, detector.process, STOP_WITHIN_S)
    assert code is not None, f"still running {waited:.1f} s after SIGTERM\n{detector.log_tail()}"
    log = detector.log_tail(60)
    assert "detector stopping" in log, log
    # it did not just die: the runtime said what it gave up on
    assert "did not finish" in log, log


async def test_tracker_stops_on_sigterm_while_the_broker_is_paused(
    start_server: Callable[[Mosquitto], Mosquitto],
    topic_prefix: str,
    processes: Processes,
) -> None:
    broker = start_server(Mosquitto())
    instance = f"trk-{uuid.uuid4().hex[:6]}"
    env = service_env(
        "tracker",
        port=broker.port,
        topic_root=topic_prefix,
        instance=instance,
        CAMERAS=CAMERA,
        GRACE_S=str(GRACE_S),
        MQTT__PUBLISH_TIMEOUT_S="60",  # an event publish awaits its PUBACK far beyond the grace time
        MQTT__KEEPALIVE_S="60",
    )
    tracker = processes.start("tracker", env, instance)
    async with observing(broker.port, topic_prefix) as obs:
        await obs.until(
            lambda s: s.status("tracker", instance) is not None,
            START_S,
            f"tracker online\n{processes.logs()}",
        )
        t = obs.topics
        # frames that start tracks (events, QoS 1) keep flowing while the broker is paused
        for frame in range(10):
            await obs.bus.publish(t.detections(CAMERA), feeds.detections(CAMERA, frame))
            await asyncio.sleep(1.0 / feeds.FPS)  # a camera's pace
        assert broker.pid is not None
        os.kill(broker.pid, signal.SIGSTOP)
        try:
            await asyncio.sleep(1.0)  # the scenario: SIGTERM comes while the broker has been paused a while
            assert tracker.process is not None
            assert tracker.alive, tracker.log_tail()
            code, waited = await asyncio.to_thread(sigterm_and_wait, tracker.process, STOP_WITHIN_S)
        finally:
            os.kill(broker.pid, signal.SIGCONT)
    assert code is not None, f"still running {waited:.1f} s after SIGTERM\n{tracker.log_tail()}"
    assert "tracker stopping" in tracker.log_tail(60), tracker.log_tail(60)


async def test_service_stuck_in_a_worker_thread_exits_after_its_budget_naming_the_thread(
    mosquitto: Mosquitto, topic_prefix: str, tmp_path: Path
) -> None:
    instance = f"stk-{uuid.uuid4().hex[:6]}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAMPUS_")}
    env.update(
        {
            "CAMPUS_STUCK_MQTT__PORT": str(mosquitto.port),
            "CAMPUS_STUCK_MQTT__TOPIC_ROOT": topic_prefix,
            "CAMPUS_STUCK_INSTANCE": instance,
            "CAMPUS_STUCK_HEARTBEAT_S": "0.5",
            "CAMPUS_STUCK_GRACE_S": str(GRACE_S),
        }
    )
    log_path = tmp_path / "stuck.log"
    process = start_script(STUCK_SERVICE, env, log_path)
    try:
        async with observing(mosquitto.port, topic_prefix) as obs:
            await obs.until(
                lambda s: s.state("stuck", instance) == "online",
                START_S,
                f"the stuck service online\n{log_path.read_text(errors='replace')}",
            )
        code, waited = await asyncio.to_thread(sigterm_and_wait, process, STOP_WITHIN_S)
        text = log_path.read_text(errors="replace")
        assert code is not None, f"still running {waited:.1f} s after SIGTERM\n{text}"
        assert code == EXIT_HUNG, text
        # the line that says what did not finish names the worker thread
        hung = [line for line in text.splitlines() if "did not stop within" in line]
        assert hung, text
        assert "thread asyncio_" in hung[0], hung[0]
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
