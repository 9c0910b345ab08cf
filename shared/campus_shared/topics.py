"""Every MQTT topic of the suite, each bound to its payload model and its QoS / retain policy.

Topics are built only here (no f-string topics elsewhere). A ``TopicTree`` owns the root (default
``campus/v1``), so tests run side by side under their own roots. ``ANY`` in place of a camera id or a
service/instance gives a subscription filter.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

from campus_shared.config import ID_PATTERN
from campus_shared.schemas.v1 import (
    CommandMessage,
    ConfigMessage,
    DetectionsMessage,
    Envelope,
    EventMessage,
    HandoffMessage,
    IdentityMessage,
    OccupancyMessage,
    SnapshotMessage,
    StatusMessage,
    TracksMessage,
)

M = TypeVar("M", bound=Envelope)
QoS = Literal[0, 1, 2]

DEFAULT_ROOT = "campus/v1"
#: Single-level wildcard, for subscription filters.
ANY = "+"
#: Commands addressed to every instance of a service.
ALL_INSTANCES = "all"

_ROOT_RE = re.compile(r"^[A-Za-z0-9_-]+(/[A-Za-z0-9_-]+)*$")
_SEGMENT_RE = re.compile(ID_PATTERN)


class TopicError(ValueError):
    """A topic segment is not allowed (wildcards, separators, upper case)."""


@dataclass(frozen=True, slots=True)
class Topic(Generic[M]):
    """A topic name (or subscription filter) with the model of its payload and its delivery policy."""

    name: str
    model: type[M]
    qos: QoS
    retain: bool

    @property
    def is_filter(self) -> bool:
        return "+" in self.name or "#" in self.name

    def shared(self, group: str) -> Topic[M]:
        """The MQTT v5 shared-subscription form ``$share/<group>/<filter>`` (never for retained topics:
        brokers do not deliver retained messages to shared subscriptions)."""
        if self.retain:
            raise TopicError(f"{self.name} is retained; retained topics need plain subscriptions")
        _segment(group)
        return Topic(f"$share/{group}/{self.name}", self.model, self.qos, self.retain)


def _segment(value: str) -> str:
    if value == ANY:
        return value
    if not _SEGMENT_RE.match(value):
        raise TopicError(f"{value!r} is not a valid topic segment (expected {ID_PATTERN})")
    return value


class TopicTree:
    """Builds the suite's topics under one root."""

    def __init__(self, root: str = DEFAULT_ROOT) -> None:
        if not _ROOT_RE.match(root):
            raise TopicError(f"{root!r} is not a valid topic root")
        self.root = root

    def _camera(self, camera_id: str, leaf: str) -> str:
        return f"{self.root}/cameras/{_segment(camera_id)}/{leaf}"

    def detections(self, camera_id: str) -> Topic[DetectionsMessage]:
        return Topic(self._camera(camera_id, "detections"), DetectionsMessage, 0, False)

    def tracks(self, camera_id: str) -> Topic[TracksMessage]:
        return Topic(self._camera(camera_id, "tracks"), TracksMessage, 0, False)

    def events(self, camera_id: str) -> Topic[EventMessage]:
        return Topic(self._camera(camera_id, "events"), EventMessage, 1, False)

    def occupancy(self, camera_id: str) -> Topic[OccupancyMessage]:
        return Topic(self._camera(camera_id, "occupancy"), OccupancyMessage, 1, True)

    def config(self, camera_id: str) -> Topic[ConfigMessage]:
        return Topic(self._camera(camera_id, "config"), ConfigMessage, 1, True)

    def snapshot(self, camera_id: str) -> Topic[SnapshotMessage]:
        return Topic(self._camera(camera_id, "snapshot"), SnapshotMessage, 1, False)

    def identity(self, camera_id: str) -> Topic[IdentityMessage]:
        return Topic(self._camera(camera_id, "identity"), IdentityMessage, 1, False)

    def handoffs(self, camera_id: str) -> Topic[HandoffMessage]:
        """A camera's exits and entries through its handoff lines (tracker -> reid, ingest). Per camera, so
        the broker's ACL and the envelope check bind each handoff to the box that sent it."""
        return Topic(self._camera(camera_id, "handoffs"), HandoffMessage, 1, False)

    def status(self, service: str, instance: str) -> Topic[StatusMessage]:
        return Topic(f"{self.root}/status/{_segment(service)}/{_segment(instance)}", StatusMessage, 1, True)

    def commands(self, service: str, instance: str) -> Topic[CommandMessage]:
        return Topic(
            f"{self.root}/commands/{_segment(service)}/{_segment(instance)}", CommandMessage, 1, False
        )

    def camera_of(self, topic_name: str) -> str | None:
        """The camera id in a camera topic's name, or None when it is not one of this tree's."""
        prefix = f"{self.root}/cameras/"
        if not topic_name.startswith(prefix):
            return None
        rest = topic_name[len(prefix) :].split("/")
        return rest[0] if len(rest) == 2 else None

    def service_instance_of(self, topic_name: str) -> tuple[str, str] | None:
        """``(service, instance)`` of a status or command topic's name, else None."""
        for kind in ("status", "commands"):
            prefix = f"{self.root}/{kind}/"
            if topic_name.startswith(prefix):
                parts = topic_name[len(prefix) :].split("/")
                if len(parts) == 2:
                    return parts[0], parts[1]
        return None

    def all_topics(self, camera_id: str = ANY) -> tuple[Topic[Envelope], ...]:
        """One of each topic (for documentation and schema tests)."""
        return (
            self.detections(camera_id),
            self.tracks(camera_id),
            self.events(camera_id),
            self.occupancy(camera_id),
            self.config(camera_id),
            self.snapshot(camera_id),
            self.identity(camera_id),
            self.handoffs(camera_id),
            self.status(ANY, ANY),
            self.commands(ANY, ANY),
        )  # type: ignore[return-value]
