"""Following a camera's retained config topic: apply only newer revisions, keep the last good one.

``ConfigFollower`` is the small piece every edge service shares. It is fed raw deliveries (valid
``ConfigMessage``s, invalid payloads and cleared retained messages alike) and says what to do; it reads no
clock and does no I/O. ``subscribe_config`` wires one to a bus subscription (with its log lines), the same
for every service that follows a camera's config.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from campus_shared.codec import peek_field
from campus_shared.config import CameraConfig
from campus_shared.errors import MessageError
from campus_shared.schemas.v1 import ConfigMessage

if TYPE_CHECKING:
    from campus_shared.mqtt import MqttBus, Subscription
    from campus_shared.topics import Topic


@dataclass(frozen=True, slots=True)
class ConfigDecision:
    """What to do with an incoming config.

    ``apply``: a newer valid revision (``config`` is set). ``ignore``: not newer than the one running.
    ``reject``: invalid; the last good config stays and ``error`` says why. ``cleared``: the retained config
    was cleared (an empty payload: the config API deleted the camera); the last config stays, not an error.
    Only the first clear in a row says ``cleared`` (to be logged once); repeats say ``ignore``.
    """

    action: Literal["apply", "ignore", "reject", "cleared"]
    config: CameraConfig | None = None
    revision: int | None = None
    error: str | None = None


class ConfigFollower:
    """The config state of one camera on an edge service."""

    def __init__(self, camera_id: str, initial: CameraConfig | None = None) -> None:
        self.camera_id = camera_id
        self.current: CameraConfig | None = initial
        self.error: str | None = None
        #: The retained config was cleared since the last config arrived.
        self.cleared = False

    @property
    def revision(self) -> int | None:
        return None if self.current is None else self.current.revision

    def offer(self, message: ConfigMessage) -> ConfigDecision:
        """A valid ``ConfigMessage`` arrived."""
        config = message.config
        if config.camera_id != self.camera_id:
            return self._reject(
                config.revision, f"config for camera {config.camera_id!r} on {self.camera_id!r}'s topic"
            )
        if self.current is not None and config.revision <= self.current.revision:
            return ConfigDecision("ignore", revision=config.revision)
        self.current = config
        self.error = None
        self.cleared = False
        return ConfigDecision("apply", config=config, revision=config.revision)

    def apply_failed(self, previous: CameraConfig | None, config: CameraConfig, reason: str) -> str:
        """The service could not apply ``config`` (an ``apply`` decision): it keeps running ``previous``,
        which becomes current again (so the same revision, sent again, is tried again). Returns the error
        that the service's status reports for the camera."""
        self.current = previous
        kept = "none" if previous is None else str(previous.revision)
        self.error = f"revision {config.revision} not applied: {reason[:500]}; keeping revision {kept}"
        return self.error

    def offer_cleared(self) -> ConfigDecision:
        """The retained config was cleared (empty payload): keep running the last config; no error."""
        if self.cleared:
            return ConfigDecision("ignore", revision=self.revision)
        self.cleared = True
        return ConfigDecision("cleared", revision=self.revision)

    def offer_invalid(self, payload: bytes, error: MessageError) -> ConfigDecision:
        """A payload on the config topic failed validation: keep the last good config."""
        revision = peek_field(payload, "config", "revision")
        rev = revision if isinstance(revision, int) else None
        return self._reject(rev, error.reason)

    def _reject(self, revision: int | None, reason: str) -> ConfigDecision:
        shown = "?" if revision is None else str(revision)
        self.error = f"revision {shown} refused: {reason}"
        return ConfigDecision("reject", revision=revision, error=self.error)


def subscribe_config(
    bus: MqttBus, topic: Topic[ConfigMessage], follower: ConfigFollower, log: logging.Logger
) -> Subscription[ConfigMessage]:
    """Subscribe to a camera's config topic with ``follower`` told of invalid payloads (last good config
    kept, logged) and of a cleared retained config (last config kept, logged once); the valid messages
    come from the returned subscription, for the caller to ``offer``."""
    cam = follower.camera_id

    def invalid(topic_name: str, payload: bytes, error: MessageError) -> None:
        decision = follower.offer_invalid(payload, error)
        log.warning("%s: keeping revision %s: %s", cam, follower.revision, decision.error)

    def cleared(topic_name: str) -> None:
        if follower.offer_cleared().action == "cleared":
            log.info("%s: retained config cleared; keeping revision %s", cam, follower.revision)

    return bus.subscribe(topic, on_invalid=invalid, on_cleared=cleared)
