"""Where the sessions' actions go, and what comes back from the robots: the live service's side of MQTT.

A session's :class:`~app.domain.RobotSettings` say where its executed actions go
(``docs/robots.md``): nowhere but the simulated child (``simulated``), a person on the page who
performs them (``operator``: nothing to send), or a robot over MQTT (``mqtt``). :class:`Robots` keeps
one MQTT connection per broker (:class:`app.robot.mqtt.MqttLinks`), made when a session first names
it, follows each session's ``done`` and ``observation`` topics while the session is live, and hands
what comes in to the service's callbacks (on the MQTT client's thread: they hand the work on).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from app.domain import RobotKind, RobotSettings
from app.live.session import Performing
from app.robot.mqtt import Incoming, MqttLinks, RobotUnreachable, broker_url, parse_broker

__all__ = ["RobotUnreachable", "Robots"]


class Robots:
    """The robots of one live service; thread-safe."""

    def __init__(
        self,
        *,
        on_message: Callable[[Incoming], None],
        on_connection: Callable[[str, bool], None],
    ) -> None:
        self._on_message = on_message
        self._on_connection = on_connection
        self._lock = threading.Lock()
        self._links: MqttLinks | None = None

    def _mqtt(self) -> MqttLinks:
        with self._lock:
            if self._links is None:
                self._links = MqttLinks(on_message=self._on_message, on_connection=self._on_connection)
            return self._links

    def follow(self, session_id: str, settings: RobotSettings) -> None:
        """Listen to the session's robot and sensors (a session with a broker), from now on."""
        if settings.broker is not None:
            self._mqtt().link(settings.broker).follow(settings.prefix, session_id)

    def unfollow(self, session_id: str, settings: RobotSettings) -> None:
        """Stop listening to the session (it ended)."""
        if settings.broker is not None and self._links is not None:
            self._mqtt().link(settings.broker).unfollow(settings.prefix, session_id)

    @staticmethod
    def on_broker(settings: RobotSettings, url: str) -> bool:
        """Whether the session's broker is the one at ``url`` (as the links spell it)."""
        return settings.broker is not None and broker_url(*parse_broker(settings.broker)) == url

    def reachable(self, settings: RobotSettings) -> bool:
        """Whether the session's robot can be sent an action now (always, without MQTT)."""
        if settings.kind is not RobotKind.MQTT or settings.broker is None:
            return True
        return self._mqtt().link(settings.broker).connected

    def deliver(self, session_id: str, settings: RobotSettings, performing: Performing) -> None:
        """Hand the action to the robot; :class:`RobotUnreachable` when the broker did not take it."""
        if settings.kind is not RobotKind.MQTT or settings.broker is None:
            return  # an operator reads it on the page; the simulated child has it already
        link = self._mqtt().link(settings.broker)
        link.publish_action(
            settings.prefix,
            session_id,
            step=performing.step,
            action=performing.action.label,
            proposal_id=performing.proposal_id,
        )

    def stop(self, session_id: str, settings: RobotSettings, *, by: str | None) -> bool:
        """Tell the robot to stop now; whether the broker took the message (``True`` without MQTT)."""
        if settings.kind is not RobotKind.MQTT or settings.broker is None:
            return True
        try:
            self._mqtt().link(settings.broker).publish_stop(
                settings.prefix, session_id, reason="emergency stop", by=by
            )
        except RobotUnreachable:
            return False
        return True

    def close(self) -> None:
        """Close every connection."""
        with self._lock:
            links, self._links = self._links, None
        if links is not None:
            links.close()
