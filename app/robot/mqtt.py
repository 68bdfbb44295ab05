"""The server's MQTT side: a session's executed action goes to a robot, its answer and the child's
sensed state come back. This docstring is the one declaration of the topics and their payloads.

Every topic is ``{prefix}/{session_id}/{kind}`` (see ``topic``); the prefix is configurable
(default ``sparc``) and may hold slashes, a session id may not.

``action`` (server → robot, QoS 1), once the decision is stored::

    {"step": 12, "action": "encouragement" | "waving" | "proposition", "proposal_id": "…"}

``done`` (robot → server, QoS 1), when the robot has performed it (or could not)::

    {"step": 12, "status": "done" | "failed", "detail": "optional text"}

``observation`` (sensor → server, QoS 1), the child's state, each value in 0..1::

    {"performance": 0.4, "engagement": 0.7, "motivation": 0.5, "coder": "optional name"}

``stop`` (server → robot, QoS 1), an emergency stop: abandon the action in progress::

    {"reason": "…", "by": "supervisor name" | null, "at": "2026-05-09T07:35:25.123456+00:00"}

A publish counts as delivered only when the broker acknowledged it (PUBACK) within
``ack_timeout_s``; otherwise ``RobotUnreachable`` is raised and the link drops its connection and
opens a new one, so that the unacknowledged message is never sent later behind the server's back.
(If only the PUBACK was lost, the broker may still have passed the message on: the robot then
performs an action the server counts as not delivered. MQTT cannot tell the two apart.)

Threads: each link runs paho's network thread (``loop_start``). ``on_message`` and
``on_connection`` are called on that thread: they must hand their work off quickly (put it on a
queue) and must not call ``publish_*`` or ``follow`` themselves, which wait for that very thread.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Literal, get_args
from urllib.parse import urlsplit

import paho.mqtt.client as mqtt
from paho.mqtt.enums import CallbackAPIVersion, MQTTErrorCode
from paho.mqtt.reasoncodes import ReasonCode

from app.domain import ACTION_NAMES

logger = logging.getLogger(__name__)

Kind = Literal["action", "done", "observation", "stop"]
#: The topics' last segment: what the server publishes, and what it hears.
KINDS: tuple[Kind, ...] = get_args(Kind)
INCOMING: tuple[Kind, ...] = ("done", "observation")
DEFAULT_PORT = 1883
QOS = 1


def topic(prefix: str, session_id: str, kind: Kind) -> str:
    """The topic of one session's ``kind`` (``ValueError`` for a name MQTT cannot carry)."""
    if not prefix or any(c in prefix for c in "+#\0") or "" in prefix.split("/"):
        raise ValueError(f"bad topic prefix {prefix!r}: non-empty segments without '+', '#'")
    if not session_id or any(c in session_id for c in "/+#\0"):
        raise ValueError(f"bad session id {session_id!r} for a topic: no '/', '+' or '#'")
    if kind not in KINDS:
        raise ValueError(f"unknown topic kind {kind!r}: expected one of {', '.join(KINDS)}")
    return f"{prefix}/{session_id}/{kind}"


class BrokerUrlError(ValueError):
    """A broker URL we cannot use; the message says what is wrong with it."""


def parse_broker(url: str) -> tuple[str, int]:
    """``mqtt://host[:port]`` as ``(host, port)``, the port 1883 unless given."""
    parts = urlsplit(url.strip())
    if parts.scheme != "mqtt":
        said = f"'{parts.scheme}://'" if parts.scheme else "no scheme"
        raise BrokerUrlError(f"broker URL {url!r}: expected mqtt://host[:port], got {said}")
    if parts.username is not None or parts.password is not None:
        raise BrokerUrlError(f"broker URL {url!r}: user names and passwords are not supported")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise BrokerUrlError(f"broker URL {url!r}: a path, query or fragment is not supported")
    if not parts.hostname:
        raise BrokerUrlError(f"broker URL {url!r}: no host")
    try:
        port = parts.port
    except ValueError:
        raise BrokerUrlError(f"broker URL {url!r}: the port must be a number in 1..65535") from None
    if port == 0:
        raise BrokerUrlError(f"broker URL {url!r}: the port must be a number in 1..65535")
    return parts.hostname, DEFAULT_PORT if port is None else port


def broker_url(host: str, port: int) -> str:
    """The one spelling of a broker's URL (``MqttLinks`` keys its links by it)."""
    return f"mqtt://[{host}]:{port}" if ":" in host else f"mqtt://{host}:{port}"


class RobotUnreachable(RuntimeError):
    """A publish was not acknowledged: not connected, or no PUBACK within ``ack_timeout_s``."""


@dataclass(frozen=True, slots=True)
class Incoming:
    """A message on a followed session's ``done`` or ``observation`` topic.

    ``payload`` is the JSON object, or None with ``error`` saying why the payload was not one
    (the message is handed up all the same, so that the server can log it). The fields inside
    the object are not checked here: that is the session's business.
    """

    kind: Literal["done", "observation"]
    prefix: str
    session_id: str
    payload: dict[str, Any] | None
    error: str | None = None


def incoming(name: str, body: bytes | bytearray) -> Incoming | None:
    """The message on topic ``name``, or None when the topic is not a done or observation topic."""
    parts = name.split("/")
    if len(parts) < 3 or parts[-1] not in INCOMING:
        return None
    kind: Literal["done", "observation"] = "done" if parts[-1] == "done" else "observation"
    prefix, session_id = "/".join(parts[:-2]), parts[-2]
    try:
        value = json.loads(body.decode("utf-8"))
    except UnicodeDecodeError as exc:
        return Incoming(kind, prefix, session_id, None, f"payload is not UTF-8: {exc.reason}")
    except json.JSONDecodeError as exc:
        return Incoming(kind, prefix, session_id, None, f"payload is not JSON: {exc.msg} at {exc.pos}")
    if not isinstance(value, dict):
        return Incoming(
            kind, prefix, session_id, None, f"payload is JSON {type(value).__name__}, not an object"
        )
    return Incoming(kind, prefix, session_id, value)


class MqttLink:
    """One connection to one broker, shared by the sessions that name it.

    ``on_connection(True)`` is called once the link is connected and every followed session's
    topics are subscribed again; ``on_connection(False)`` when that connection drops. Both, and
    ``on_message``, run on paho's network thread (see the module's docstring).
    """

    def __init__(
        self,
        url: str,
        *,
        on_message: Callable[[Incoming], None],
        on_connection: Callable[[bool], None] | None = None,
        client_id: str | None = None,
        ack_timeout_s: float = 5.0,
    ) -> None:
        self.host, self.port = parse_broker(url)
        self.url = broker_url(self.host, self.port)
        self.ack_timeout_s = ack_timeout_s
        self._on_message = on_message
        self._on_connection = on_connection
        self._client_id = client_id
        # _lock guards which client is current and what is followed; _cond the connection's
        # state and the broker's acknowledgements (mids) that publishers and followers wait for.
        self._lock = threading.Lock()
        self._cond = threading.Condition()
        self._follows: set[tuple[str, str]] = set()
        self._up = False
        self._acked: set[int] = set()
        self._resubscribe_mid: int | None = None
        self._started = False
        self._closed = False
        self._client = self._new_client()

    # -- the connection ------------------------------------------------------------------------

    def start(self) -> None:
        """Connect in the background and return at once; the link reconnects by itself."""
        with self._lock:
            if self._started or self._closed:
                return
            self._started = True
            client = self._client
        self._run(client)

    def wait_connected(self, timeout: float) -> bool:
        """Wait until the link is connected (and subscribed); False after ``timeout`` seconds."""
        with self._cond:
            return self._cond.wait_for(lambda: self._up, timeout)

    @property
    def connected(self) -> bool:
        """True while the broker is connected and the followed sessions are subscribed."""
        return self._up

    def close(self) -> None:
        """Disconnect and stop the network thread (no ``on_connection`` call follows)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            client = self._client
        with self._cond:
            self._up = False
            self._cond.notify_all()
        client.disconnect()
        client.loop_stop()

    # -- sessions ------------------------------------------------------------------------------

    def follow(self, prefix: str, session_id: str) -> None:
        """Subscribe a session's done and observation topics, now and on every reconnection.

        When connected, returns once the broker granted the subscription (or after
        ``ack_timeout_s``); when not, the subscription is made as the link connects.
        """
        topics = [(topic(prefix, session_id, kind), QOS) for kind in INCOMING]
        with self._lock:
            self._follows.add((prefix, session_id))
            client = self._client
        if not client.is_connected():
            return  # on_connect subscribes every followed session
        rc, mid = client.subscribe(topics)
        if rc == MQTTErrorCode.MQTT_ERR_SUCCESS and mid is not None:
            self._wait_ack(client, mid)

    def unfollow(self, prefix: str, session_id: str) -> None:
        """Stop hearing a session's done and observation topics (waits like ``follow``)."""
        with self._lock:
            self._follows.discard((prefix, session_id))
            client = self._client
        if not client.is_connected():
            return
        rc, mid = client.unsubscribe([topic(prefix, session_id, kind) for kind in INCOMING])
        if rc == MQTTErrorCode.MQTT_ERR_SUCCESS and mid is not None:
            self._wait_ack(client, mid)

    def publish_action(
        self, prefix: str, session_id: str, *, step: int, action: str, proposal_id: str
    ) -> None:
        """Send the executed action; returns once the broker acknowledged it, else RobotUnreachable."""
        if action not in ACTION_NAMES:
            raise ValueError(f"unknown action {action!r}: expected one of {', '.join(ACTION_NAMES)}")
        payload = {"step": int(step), "action": action, "proposal_id": str(proposal_id)}
        self._publish(topic(prefix, session_id, "action"), payload)

    def publish_stop(self, prefix: str, session_id: str, *, reason: str, by: str | None) -> None:
        """Send an emergency stop; returns once the broker acknowledged it, else RobotUnreachable."""
        at = datetime.now(UTC).isoformat()
        self._publish(topic(prefix, session_id, "stop"), {"reason": reason, "by": by, "at": at})

    # -- publishing ----------------------------------------------------------------------------

    def _publish(self, name: str, payload: dict[str, Any]) -> None:
        body = json.dumps(payload, separators=(",", ":")).encode()
        with self._lock:
            client, closed = self._client, self._closed
        if closed:
            raise RobotUnreachable(f"{self.url}: the link is closed")
        if not self._up:
            raise RobotUnreachable(f"{self.url}: not connected, {name} not sent")
        try:
            info = client.publish(name, body, qos=QOS)
            acked = info.rc == MQTTErrorCode.MQTT_ERR_SUCCESS and self._wait_ack(client, info.mid)
        except (RuntimeError, ValueError) as exc:  # paho's own "not queued" / "not published"
            logger.warning("publish on %s failed: %s", name, exc)
            acked = False
        if not acked:
            self._reset(client)
            raise RobotUnreachable(
                f"{self.url}: {name} not acknowledged within {self.ack_timeout_s:g} s (connection lost?)"
            )

    def _wait_ack(self, client: mqtt.Client, mid: int) -> bool:
        """Wait for the broker's acknowledgement of ``mid``; False if the connection went first."""
        deadline = time.monotonic() + self.ack_timeout_s
        with self._cond:
            try:
                while mid not in self._acked:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or self._client is not client or not client.is_connected():
                        return False
                    self._cond.wait(remaining)
                return True
            finally:
                self._acked.discard(mid)

    def _reset(self, client: mqtt.Client) -> None:
        """Replace ``client`` by a fresh one, so that what it still holds unsent is never sent."""
        with self._lock:
            if self._client is not client or self._closed:
                return  # another publisher reset it already
            self._client = fresh = self._new_client()
        logger.info("broker %s: a publish was not acknowledged; opening a new connection", self.url)
        self._set_up(False)
        with self._cond:
            self._acked.clear()
            self._resubscribe_mid = None
        client.disconnect()
        client.loop_stop()
        self._run(fresh)

    # -- paho's side (these run on its network thread) -----------------------------------------

    def _new_client(self) -> mqtt.Client:
        client = mqtt.Client(
            CallbackAPIVersion.VERSION2,
            client_id=self._client_id or "",
            protocol=mqtt.MQTTv311,
            clean_session=True,
        )
        # paho types the delays as int, but it computes with floats; 0.2 s makes recovery quick.
        client.reconnect_delay_set(min_delay=0.2, max_delay=2)  # type: ignore[arg-type]
        client.on_connect = self._handle_connect
        client.on_disconnect = self._handle_disconnect
        client.on_subscribe = self._handle_subscribe
        client.on_publish = self._handle_publish
        client.on_unsubscribe = self._handle_unsubscribe
        client.on_message = self._handle_message
        return client

    def _run(self, client: mqtt.Client) -> None:
        client.connect_async(self.host, self.port, keepalive=10)
        client.loop_start()

    def _handle_connect(self, client: mqtt.Client, _u: Any, _f: Any, reason: ReasonCode, _p: Any) -> None:
        if client is not self._client or reason.is_failure:
            if reason.is_failure:
                logger.warning("broker %s refused the connection: %s", self.url, reason)
            return
        sock = client.socket()
        if isinstance(sock, socket.socket):
            # Without it, Nagle holds a PUBLISH behind our last PUBACK until the broker's delayed
            # ACK (~40 ms): measured, every action after the first took 34 ms more to be acked.
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._lock:
            topics = [(topic(p, s, kind), QOS) for p, s in sorted(self._follows) for kind in INCOMING]
        logger.info("broker %s connected (%d topics to subscribe)", self.url, len(topics))
        if not topics:
            self._set_up(True)
            return
        rc, mid = client.subscribe(topics)
        if rc == MQTTErrorCode.MQTT_ERR_SUCCESS:
            with self._cond:
                self._resubscribe_mid = mid

    def _handle_subscribe(
        self, client: mqtt.Client, _u: Any, mid: int, codes: list[ReasonCode], _p: Any
    ) -> None:
        if client is not self._client:
            return
        refused = [str(c) for c in codes if c.is_failure]
        if refused:
            logger.warning("broker %s refused %d subscription(s): %s", self.url, len(refused), refused)
        with self._cond:
            again = mid == self._resubscribe_mid
            if again:
                self._resubscribe_mid = None
            else:
                self._acked.add(mid)
                self._cond.notify_all()
        if again:
            self._set_up(True)

    def _handle_publish(self, client: mqtt.Client, _u: Any, mid: int, _r: Any, _p: Any) -> None:
        self._ack(client, mid)

    def _handle_unsubscribe(self, client: mqtt.Client, _u: Any, mid: int, _r: Any, _p: Any) -> None:
        self._ack(client, mid)

    def _ack(self, client: mqtt.Client, mid: int) -> None:
        if client is not self._client:
            return
        with self._cond:
            self._acked.add(mid)
            self._cond.notify_all()

    def _handle_disconnect(self, client: mqtt.Client, _u: Any, _f: Any, reason: ReasonCode, _p: Any) -> None:
        if client is self._client:
            logger.info("broker %s disconnected: %s", self.url, reason)
            self._set_up(False)

    def _handle_message(self, client: mqtt.Client, _u: Any, message: mqtt.MQTTMessage) -> None:
        if client is not self._client:
            return
        parsed = incoming(message.topic, message.payload)
        if parsed is None:
            return
        try:
            self._on_message(parsed)
        except Exception:  # an exception here would stop paho's thread, and the link with it
            logger.exception("on_message failed for %s", message.topic)

    def _set_up(self, up: bool) -> None:
        with self._cond:
            changed = self._up != up and not self._closed
            self._up = up and not self._closed
            self._cond.notify_all()
        if changed and self._on_connection is not None:
            try:
                self._on_connection(up)
            except Exception:
                logger.exception("on_connection(%s) failed for %s", up, self.url)


class MqttLinks:
    """One link per broker, made and started when a session first names it."""

    def __init__(
        self,
        *,
        on_message: Callable[[Incoming], None],
        on_connection: Callable[[str, bool], None] | None = None,
        ack_timeout_s: float = 5.0,
    ) -> None:
        self._on_message = on_message
        self._on_connection = on_connection
        self._ack_timeout_s = ack_timeout_s
        self._links: dict[str, MqttLink] = {}
        self._lock = threading.Lock()

    def link(self, url: str) -> MqttLink:
        """The started link to ``url`` (``BrokerUrlError`` for a URL we cannot use)."""
        key = broker_url(*parse_broker(url))
        with self._lock:
            found = self._links.get(key)
            if found is None:
                on_connection = self._on_connection
                report = None if on_connection is None else (lambda up: on_connection(key, up))
                found = MqttLink(
                    key, on_message=self._on_message, on_connection=report, ack_timeout_s=self._ack_timeout_s
                )
                self._links[key] = found
                found.start()
        return found

    def close(self) -> None:
        """Close every link."""
        with self._lock:
            links, self._links = list(self._links.values()), {}
        for link in links:
            link.close()
