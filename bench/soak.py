"""Load and soak harness: N simulated cameras through a real Mosquitto into the real services (processes).

Each simulated camera is a detector stand-in publishing ``detections`` (QoS 0) at ``--fps`` with people who
come and go (so tracks start and end all the time) and, every ``--pair-every-s`` seconds, an exit/entry
handoff pair. The services run as processes exactly as in production (``python -m campus_<svc>``): tracker
processes (``--cameras-per-tracker`` cameras each), reid, ingest (VictoriaMetrics + Redis) and the config
service (SQLite + Redis; it follows every status, event and occupancy). Detectors themselves are not run
(frames and ONNX are per edge box; their cost is in benchmarks 30/40).

Sampled every ``--sample-s`` seconds: the resident memory (``VmRSS`` in /proc) of every service process
and its status stats. Reported: memory at the end of the warm-up and at the end, its least-squares slope
(MiB per minute) over the run after the warm-up, queue-related stats (drop-oldest drops, ingest buffer and
spool), lag (the tracker's frame latency; events from the simulated frame's capture to the observer,
first vs last third of the run), and end-to-end counts: every reliable event numbered without a gap, one
identity per entry, QoS 0 frames dropped. The reference measured in the same run is the broker's own round
trip (a QoS 1 message from the observer to itself) and the memory at the end of the warm-up.

    .venv/bin/python bench/soak.py --minutes 30            # writes docs/benchmarks/81_soak.md
    .venv/bin/python bench/bench_80_load.py                # the 60 s run: docs/benchmarks/80_load.md
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime as dt
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from campus_shared.mqtt import MqttBus, MqttSettings  # noqa: E402
from campus_shared.schemas.v1 import (  # noqa: E402
    CommandMessage,
    EventMessage,
    IdentityMessage,
    StatusMessage,
)
from campus_shared.topics import ANY, TopicTree  # noqa: E402

from tests.integration.faults import feeds  # noqa: E402
from tests.integration.faults.procs import MODULES, PREFIXES  # noqa: E402
from tests.support.servers import Mosquitto, Redis, VictoriaMetrics, free_port  # noqa: E402

OUT_DIR = ROOT / "docs" / "benchmarks"
#: Publisher connections the simulated cameras share (a real site has one per box; fewer keeps the
#: simulator's own CPU small on a 2-core machine).
PUBLISHER_CONNECTIONS = 5
#: Seconds at the start left out of the memory slope and lag windows (imports, connections, first frames).
WARMUP_S = 15.0
#: Seconds after the load stops for the last events and identities to arrive.
DRAIN_S = 8.0
#: Frames without people sent per camera at the end, so every open track ends.
FLUSH_FRAMES = 60
#: Status stats that show a queue filling or overflowing.
QUEUE_STATS = (
    "mqtt_queue_dropped",
    "mqtt_publish_dropped",
    "buffered_points",
    "spool_batches",
    "points_dropped",
)
#: Broker round trips measured per sample (the reference).
RTT_PROBES = 3
PAGE_KIB = 1024.0


@dataclass(frozen=True)
class LoadPlan:
    """What to run: cameras, frame rate, handoff rate, durations (seconds)."""

    cameras: int
    fps: float
    duration_s: float
    sample_s: float
    cameras_per_tracker: int
    pair_every_s: float


@dataclass
class ServiceRun:
    """One service process and what was sampled from it."""

    service: str
    instance: str
    process: subprocess.Popen[bytes]
    log_path: Path
    rss_mib: list[tuple[float, float]] = field(default_factory=list)  # (seconds since start, MiB)


@dataclass
class Observed:
    events: dict[tuple[str, str], dict[str, int]] = field(
        default_factory=dict
    )  # (producer, camera) -> id->seq
    event_lag_s: list[tuple[float, float]] = field(default_factory=list)  # (seconds since start, lag)
    identities: dict[str, IdentityMessage] = field(default_factory=dict)
    statuses: dict[tuple[str, str], StatusMessage] = field(default_factory=dict)
    answered: set[str] = field(default_factory=set)
    rtt_s: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class LoadResult:
    """Everything a report needs (see ``render``)."""

    plan: LoadPlan
    started_at: dt.datetime
    wall_s: float
    load_average: float
    services: list[ServiceRun]
    samples: list[tuple[float, dict[str, dict[str, float]]]]  # (t, instance -> stats)
    observed: Observed
    frames_sent: int
    frames_dropped_by_sender: int
    entries_sent: int
    cameras: list[str]
    command: str


def rss_mib(pid: int) -> float | None:
    """Resident memory of ``pid`` in MiB (``VmRSS`` of /proc/PID/status), None once it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / PAGE_KIB
    except OSError:
        return None
    return None


def slope_per_min(points: Sequence[tuple[float, float]]) -> float:
    """Least-squares slope of ``(seconds, value)`` points, in value units per minute (0 for < 2 points)."""
    if len(points) < 2:
        return 0.0
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    den = sum((x - mx) ** 2 for x in xs)
    if den == 0:
        return 0.0
    return 60.0 * sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / den


def quantile(values: Sequence[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * (len(ordered) - 1) + 0.5))]


def _env(service: str, instance: str, broker: Mosquitto, root: str, **settings: str) -> dict[str, str]:
    prefix = PREFIXES[service]
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAMPUS_")}
    env |= {
        f"{prefix}MQTT__PORT": str(broker.port),
        f"{prefix}MQTT__TOPIC_ROOT": root,
        f"{prefix}INSTANCE": instance,
        f"{prefix}HEARTBEAT_S": "2",
        f"{prefix}LOG_LEVEL": "WARNING",
    }
    env |= {f"{prefix}{k}": v for k, v in settings.items()}
    return env


def start_services(
    plan: LoadPlan, cameras: list[str], broker: Mosquitto, redis: Redis, victoria: VictoriaMetrics, tmp: Path
) -> list[ServiceRun]:
    root_env: list[tuple[str, str, dict[str, str]]] = []
    run = uuid.uuid4().hex[:6]
    root = _root_of(broker)
    for i in range(0, len(cameras), plan.cameras_per_tracker):
        group = cameras[i : i + plan.cameras_per_tracker]
        instance = f"trk{i // plan.cameras_per_tracker}-{run}"
        root_env.append(
            ("tracker", instance, _env("tracker", instance, broker, root, CAMERAS=",".join(group)))
        )
    root_env += [
        (
            "reid",
            f"reid-{run}",
            _env(
                "reid",
                f"reid-{run}",
                broker,
                root,
                REDIS_URL=redis.url(1),
                MQTT__CLIENT_ID=f"campus-reid-{run}",
                MQTT__SESSION_EXPIRY_S="600",
            ),
        ),
        (
            "ingest",
            f"ingest-{run}",
            _env(
                "ingest",
                f"ingest-{run}",
                broker,
                root,
                INFLUX__URL=victoria.url,
                REDIS__URL=redis.url(2),
                SPOOL_DIR=str(tmp / "spool"),
                HA__ENABLED="false",
            ),
        ),
        (
            "config-api",
            f"api-{run}",
            _env(
                "config-api",
                f"api-{run}",
                broker,
                root,
                DATABASE_URL=f"sqlite+aiosqlite:///{tmp / 'config.db'}",
                REDIS_URL=redis.url(3),
                HTTP_PORT=str(free_port()),
                OIDC__ISSUER="http://127.0.0.1:9/realms/campus",
                WEB_ENABLED="false",
            ),
        ),
    ]
    runs = []
    for service, instance, env in root_env:
        log_path = tmp / f"{instance}.log"
        with log_path.open("ab") as log:
            proc = subprocess.Popen(
                [sys.executable, "-m", MODULES[service]],
                env=env,
                cwd=tmp,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        runs.append(ServiceRun(service, instance, proc, log_path))
    return runs


_ROOTS: dict[int, str] = {}


def _root_of(broker: Mosquitto) -> str:
    return _ROOTS.setdefault(broker.port, f"load-{uuid.uuid4().hex[:6]}/campus/v1")


def stop_services(runs: Sequence[ServiceRun]) -> dict[str, int | None]:
    codes: dict[str, int | None] = {}
    for run in runs:
        if run.process.poll() is None:
            run.process.terminate()
    for run in runs:
        try:
            codes[run.instance] = run.process.wait(20)
        except subprocess.TimeoutExpired:
            run.process.kill()
            codes[run.instance] = run.process.wait(10)
    return codes


class Observer:
    """Counts events (by producer and camera), identities, statuses and the broker round trip."""

    def __init__(self, broker: Mosquitto, root: str, t0: float) -> None:
        self.topics = TopicTree(root)
        self.t0 = t0
        self.seen = Observed()
        self.bus = MqttBus(
            MqttSettings(
                port=broker.port,
                topic_root=root,
                client_id=f"load-observer-{uuid.uuid4().hex[:6]}",
                session_expiry_s=600,
                reliable_queue_size=1_000_000,
            )
        )
        self._rtt_topic = self.topics.commands("load-observer", "rtt")
        self._rtt_sent: dict[str, float] = {}
        self._tasks: list[asyncio.Task[None]] = []

    async def start(self) -> None:
        t = self.topics
        events = self.bus.subscribe(t.events(ANY))
        occupancy = self.bus.subscribe(t.occupancy(ANY))
        identities = self.bus.subscribe(t.identity(ANY))
        statuses = self.bus.subscribe(t.status(ANY, ANY))
        rtt = self.bus.subscribe(self._rtt_topic)

        async def on_events() -> None:
            while True:
                msg: EventMessage = (await events.get()).message
                key = (msg.producer, msg.camera_id or "")
                self.seen.events.setdefault(key, {})[msg.message_id] = msg.seq
                now = dt.datetime.now(dt.UTC)
                self.seen.event_lag_s.append(
                    (time.monotonic() - self.t0, (now - msg.captured_at).total_seconds())
                )

        async def on_occupancy() -> None:
            # the tracker numbers events and occupancy messages from one counter per camera
            while True:
                msg = (await occupancy.get()).message
                key = (msg.producer, msg.camera_id or "")
                self.seen.events.setdefault(key, {})[msg.message_id] = msg.seq

        async def on_identities() -> None:
            while True:
                msg = (await identities.get()).message
                self.seen.identities[msg.message_id] = msg

        async def on_statuses() -> None:
            while True:
                msg = (await statuses.get()).message
                self.seen.statuses[(msg.service, msg.instance)] = msg
                if msg.answered_request_id:
                    self.seen.answered.add(msg.answered_request_id)

        async def on_rtt() -> None:
            while True:
                msg = (await rtt.get()).message
                sent = self._rtt_sent.pop(msg.request_id, None)
                if sent is not None:
                    self.seen.rtt_s.append(time.monotonic() - sent)

        self._tasks = [
            asyncio.create_task(c())
            for c in (self.bus.run, on_events, on_occupancy, on_identities, on_statuses, on_rtt)
        ]
        await self.bus.wait_connected(30.0)

    async def probe_rtt(self) -> None:
        for _ in range(RTT_PROBES):
            request_id = uuid.uuid4().hex
            self._rtt_sent[request_id] = time.monotonic()
            await self.bus.publish(
                self._rtt_topic,
                CommandMessage(
                    captured_at=dt.datetime.now(dt.UTC),
                    producer="load/observer",
                    command="ping",
                    request_id=request_id,
                ),
            )
            await asyncio.sleep(0.02)

    async def ping(self, service: str, instance: str) -> None:
        request_id = uuid.uuid4().hex
        await self.bus.publish(
            self.topics.commands(service, instance),
            CommandMessage(
                captured_at=dt.datetime.now(dt.UTC),
                producer="load/observer",
                command="ping",
                request_id=request_id,
            ),
        )

    async def close(self) -> None:
        await self.bus.close()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task


async def _simulate(
    plan: LoadPlan, cameras: list[str], root: str, broker: Mosquitto, stop_at: float
) -> tuple[int, int, int]:
    """Publish every camera's frames (and handoff pairs) until ``stop_at``; then empty frames so tracks end.
    Returns (frames sent, frames dropped by the sender's bus, entries sent)."""
    t = TopicTree(root)
    buses = [
        MqttBus(MqttSettings(port=broker.port, topic_root=root, publish_timeout_s=30.0))
        for _ in range(PUBLISHER_CONNECTIONS)
    ]
    runners = [asyncio.create_task(b.run()) for b in buses]
    for bus in buses:
        await bus.wait_connected(30.0)
    sent = 0
    entries = 0
    period = 1.0 / plan.fps
    frame = 0
    next_pair = time.monotonic() + plan.pair_every_s / max(1, len(cameras))
    pair = 0
    try:
        tick = time.monotonic()
        while time.monotonic() < stop_at:
            for k, cam in enumerate(cameras):
                await buses[k % len(buses)].publish(t.detections(cam), feeds.detections(cam, frame + 7 * k))
                sent += 1
            if time.monotonic() >= next_pair:
                k = pair % len(cameras)
                other = cameras[(k + 1) % len(cameras)]
                await buses[0].publish(
                    t.handoffs(cameras[k]),
                    feeds.handoff("exit", pair, exit_camera=cameras[k], entry_camera=other),
                )
                await buses[0].publish(
                    t.handoffs(other),
                    feeds.handoff("entry", pair, exit_camera=cameras[k], entry_camera=other),
                )
                entries += 1
                pair += 1
                next_pair += plan.pair_every_s / max(1, len(cameras))
            frame += 1
            tick += period
            await asyncio.sleep(max(0.0, tick - time.monotonic()))
        for _ in range(FLUSH_FRAMES):
            for k, cam in enumerate(cameras):
                empty = feeds.detections(cam, frame + 7 * k).model_copy(update={"detections": ()})
                await buses[k % len(buses)].publish(t.detections(cam), empty)
                sent += 1
            frame += 1
            tick += period
            await asyncio.sleep(max(0.0, tick - time.monotonic()))
    finally:
        dropped = sum(b.stats.publish_dropped for b in buses)
        for bus in buses:
            await bus.close()
        for r in runners:
            r.cancel()
        await asyncio.gather(*runners, return_exceptions=True)
    return sent, dropped, entries


async def run_load(plan: LoadPlan, command: str) -> LoadResult:
    """Start the servers and services, run the load, sample, stop everything; the measurements."""
    started_at = dt.datetime.now(dt.UTC)
    load_average = os.getloadavg()[0]
    cameras = [f"lc{i:03d}" for i in range(plan.cameras)]
    with tempfile.TemporaryDirectory(prefix="campus-load-") as tmp_dir:
        tmp = Path(tmp_dir)
        broker = Mosquitto(extra_config=["max_queued_messages 100000"]).start()
        redis = Redis().start()
        victoria = VictoriaMetrics().start()
        runs: list[ServiceRun] = []
        observer: Observer | None = None
        try:
            root = _root_of(broker)
            t0 = time.monotonic()
            observer = Observer(broker, root, t0)
            await observer.start()
            runs = start_services(plan, cameras, broker, redis, victoria, tmp)
            # wait until every service reports online (its first heartbeat)
            deadline = time.monotonic() + 90.0
            while not all((r.service, r.instance) in observer.seen.statuses for r in runs):
                for r in runs:
                    if r.process.poll() is not None:
                        raise RuntimeError(
                            f"{r.instance} ended while starting:\n{r.log_path.read_text()[-2000:]}"
                        )
                if time.monotonic() > deadline:
                    raise RuntimeError("services did not come online within 90 s")
                await asyncio.sleep(0.2)
            t0 = time.monotonic()
            observer.t0 = t0
            stop_at = t0 + plan.duration_s
            sim = asyncio.create_task(_simulate(plan, cameras, root, broker, stop_at))
            samples: list[tuple[float, dict[str, dict[str, float]]]] = []
            while not sim.done():
                now = time.monotonic() - t0
                for r in runs:
                    value = rss_mib(r.process.pid)
                    if value is not None:
                        r.rss_mib.append((now, value))
                    await observer.ping(r.service, r.instance)
                await observer.probe_rtt()
                await asyncio.sleep(0.5)
                samples.append(
                    (now, {inst: dict(msg.stats) for (_, inst), msg in observer.seen.statuses.items()})
                )
                await asyncio.wait({sim}, timeout=max(0.0, plan.sample_s - 0.5))
            frames_sent, frames_dropped, entries = await sim
            await asyncio.sleep(DRAIN_S)
            for r in runs:
                await observer.ping(r.service, r.instance)
            await asyncio.sleep(1.0)
            now = time.monotonic() - t0
            samples.append(
                (now, {inst: dict(msg.stats) for (_, inst), msg in observer.seen.statuses.items()})
            )
            return LoadResult(
                plan=plan,
                started_at=started_at,
                wall_s=now,
                load_average=load_average,
                services=runs,
                samples=samples,
                observed=observer.seen,
                frames_sent=frames_sent,
                frames_dropped_by_sender=frames_dropped,
                entries_sent=entries,
                cameras=cameras,
                command=command,
            )
        finally:
            if observer is not None:
                await observer.close()
            codes = stop_services(runs)
            for r in runs:
                if codes.get(r.instance) not in (0, None):
                    print(f"{r.instance} exited with {codes[r.instance]}; log tail:", file=sys.stderr)
                    print(r.log_path.read_text()[-1500:], file=sys.stderr)
            victoria.stop()
            redis.stop()
            broker.stop()


def _stat_series(result: LoadResult, instance: str, name: str) -> list[float]:
    return [stats[instance][name] for _, stats in result.samples if name in stats.get(instance, {})]


def _last(result: LoadResult, instance: str, name: str) -> float:
    series = _stat_series(result, instance, name)
    return series[-1] if series else float("nan")


def render(result: LoadResult, title: str) -> str:
    """The markdown section of a load or soak run."""
    p = result.plan
    obs = result.observed
    lines = [
        f"## {title}",
        "",
        f"- command: `{result.command}`",
        f"- date: {result.started_at:%Y-%m-%d %H:%M} UTC; machine: {platform.machine()}, "
        f"{os.cpu_count()} cores "
        f"(shared with other work; load average at start {result.load_average:.1f}), Python "
        f"{platform.python_version()}; measured for {result.wall_s:.0f} s",
        f"- load: {p.cameras} simulated cameras x {p.fps:g} FPS (detections, QoS 0, people coming and going: "
        f"tracks start and end all the time) through one Mosquitto; an exit/entry handoff pair every "
        f"{p.pair_every_s / p.cameras:.2f} s; services as processes: "
        + ", ".join(f"{r.service} `{r.instance}`" for r in result.services)
        + f" ({p.cameras_per_tracker} cameras per tracker process); VictoriaMetrics and Redis as servers",
        f"- sampled every {p.sample_s:g} s; the first {WARMUP_S:g} s are warm-up (left out of slopes and lag "
        "windows)",
        "",
        "### Memory (resident set, MiB)",
        "",
        "| service | instance | after warm-up | end | max | growth | slope MiB/min (after warm-up) "
        "| end / after warm-up |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in result.services:
        after = [v for t, v in r.rss_mib if t >= WARMUP_S] or [v for _, v in r.rss_mib]
        pts = [(t, v) for t, v in r.rss_mib if t >= WARMUP_S]
        if not after:
            lines.append(f"| {r.service} | {r.instance} | - | - | - | - | - | - |")
            continue
        lines.append(
            f"| {r.service} | {r.instance} | {after[0]:.1f} | {after[-1]:.1f} | {max(after):.1f} | "
            f"{after[-1] - after[0]:+.1f} | {slope_per_min(pts):+.2f} | {after[-1] / after[0]:.3f} |"
        )
    trackers = [r for r in result.services if r.service == "tracker"]
    latencies = [
        stats[r.instance][f"{cam}.latency_ms"]
        for t, stats in result.samples
        if t >= WARMUP_S
        for r in trackers
        for cam in result.cameras
        if f"{cam}.latency_ms" in stats.get(r.instance, {})
    ]
    lag = [(t, v) for t, v in obs.event_lag_s if t >= WARMUP_S]
    third = (result.plan.duration_s - WARMUP_S) / 3.0
    first = [v for t, v in lag if t < WARMUP_S + third]
    last = [v for t, v in lag if WARMUP_S + 2 * third <= t <= result.plan.duration_s]
    rtt = sorted(obs.rtt_s)
    rtt_p50 = quantile(rtt, 0.5)
    lines += [
        "",
        "### Queues and lag",
        "",
        "| what | value |",
        "|---|---|",
        "| tracker frame latency (now - captured_at when processed), all cameras and samples: p50/p99/max ms "
        f"| {quantile(latencies, 0.5):.1f} / {quantile(latencies, 0.99):.1f} "
        f"/ {max(latencies, default=float('nan')):.1f} |",
        "| event lag, frame capture to observer, first third of the run: p50 / p99 s "
        f"| {quantile(first, 0.5):.3f} / {quantile(first, 0.99):.3f} |",
        "| event lag, last third of the run: p50 / p99 s "
        f"| {quantile(last, 0.5):.3f} / {quantile(last, 0.99):.3f} |",
        f"| reference: broker round trip (QoS 1, observer to itself), p50 / p99 s ({len(rtt)} probes) | "
        f"{rtt_p50:.4f} / {quantile(rtt, 0.99):.4f} |",
        f"| event lag p50 / broker round trip p50 (last third) | {quantile(last, 0.5) / rtt_p50:.1f}x |"
        if rtt and last
        else "| event lag / broker round trip | - |",
    ]
    for r in result.services:
        for name in (
            "mqtt_queue_dropped",
            "mqtt_publish_dropped",
            "buffered_points",
            "spool_batches",
            "points_dropped",
        ):
            series = _stat_series(result, r.instance, name)
            if series and (name in ("mqtt_queue_dropped", "mqtt_publish_dropped") or r.service == "ingest"):
                lines.append(
                    f"| {r.service} `{r.instance}` {name}: max over the run / at end "
                    f"| {max(series):.0f} / {series[-1]:.0f} |"
                )
    # end-to-end counts
    gaps = 0
    duplicates_ok = 0
    events_total = 0
    for seqs_by_id in obs.events.values():
        seqs = sorted(seqs_by_id.values())
        events_total += len(seqs)
        expected = set(range(1, max(seqs) + 1)) if seqs else set()
        gaps += len(expected - set(seqs))
        duplicates_ok += len(seqs) - len(set(seqs))
    answered = {i.track_id for i in obs.identities.values()}
    frames_done = sum(
        _last(result, r.instance, f"{cam}.frames")
        for r in trackers
        for cam in result.cameras
        if f"{cam}.frames" in result.samples[-1][1].get(r.instance, {})
    )
    reid = next((r for r in result.services if r.service == "reid"), None)
    matched = _last(result, reid.instance, "matched") if reid else float("nan")
    lines += [
        "",
        "### End-to-end counts",
        "",
        "| what | value |",
        "|---|---|",
        "| reliable messages received (tracker events and occupancy, per producer and camera) "
        f"| {events_total} |",
        f"| missing from the per-camera sequence (lost) | {gaps} |",
        "| entries sent / identities received (distinct entries) "
        f"| {result.entries_sent} / {len(answered)} |",
        f"| reid matched (status) | {matched:.0f} |",
        f"| detections sent / dropped by the sender while disconnected / processed by the trackers | "
        f"{result.frames_sent} / {result.frames_dropped_by_sender} / {frames_done:.0f} |",
        f"| QoS 0 frames not processed (dropped between sender and tracker, counted) | "
        f"{result.frames_sent - result.frames_dropped_by_sender - frames_done:.0f} |",
    ]
    return "\n".join(lines) + "\n"


def parse(argv: Sequence[str] | None, default_minutes: float) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--minutes", type=float, default=default_minutes, help="load duration")
    parser.add_argument("--cameras", type=int, default=50)
    parser.add_argument("--fps", type=float, default=5.0, help="frames per second per camera")
    parser.add_argument("--cameras-per-tracker", type=int, default=25)
    parser.add_argument("--pair-every-s", type=float, default=20.0, help="per camera: one handoff pair every")
    parser.add_argument("--sample-s", type=float, default=0.0, help="sampling period (default: by duration)")
    parser.add_argument("--out", type=Path, default=None)
    return parser.parse_args(argv)


def plan_of(args: argparse.Namespace) -> LoadPlan:
    duration_s = 60.0 * float(args.minutes)
    sample_s = float(args.sample_s) or (2.0 if duration_s <= 120 else 10.0)
    return LoadPlan(
        cameras=int(args.cameras),
        fps=float(args.fps),
        duration_s=duration_s,
        sample_s=sample_s,
        cameras_per_tracker=int(args.cameras_per_tracker),
        pair_every_s=float(args.pair_every_s),
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(argv, default_minutes=30.0)
    command = ".venv/bin/python bench/soak.py " + " ".join(sys.argv[1:] if argv is None else argv)
    result = asyncio.run(run_load(plan_of(args), command.strip()))
    out = args.out or OUT_DIR / "81_soak.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render(result, f"81 soak: {result.plan.cameras} cameras for {args.minutes:g} min"))
    print(out.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
