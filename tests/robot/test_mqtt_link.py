"""The server's MQTT link against real Mosquitto brokers (the shared one and a test's own)."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterator

import pytest

from app.robot import BrokerUrlError, Incoming, MqttLink, MqttLinks, RobotUnreachable, parse_broker, topic
from tests.brokers import WAIT_S, MqttProbe, OwnBroker, unique_prefix


class Heard:
    """What a link hands up, in queues a test can wait on."""

    def __init__(self) -> None:
        self.messages: queue.Queue[Incoming] = queue.Queue()
        self.connection: queue.Queue[bool] = queue.Queue()

    def message(self, timeout: float = WAIT_S) -> Incoming:
        return self.messages.get(timeout=timeout)

    def up_or_down(self, timeout: float = WAIT_S) -> bool:
        return self.connection.get(timeout=timeout)


@pytest.fixture
def heard() -> Heard:
    return Heard()


@pytest.fixture
def make_link(heard: Heard) -> Iterator[Callable[..., MqttLink]]:
    links: list[MqttLink] = []

    def make(url: str, ack_timeout_s: float = 5.0) -> MqttLink:
        put, told = heard.messages.put, heard.connection.put
        link = MqttLink(url, on_message=put, on_connection=told, ack_timeout_s=ack_timeout_s)
        links.append(link)
        link.start()
        assert link.wait_connected(WAIT_S), f"not connected to {url}"
        return link

    yield make
    for link in links:
        link.close()


def test_an_action_is_delivered_once_in_order_with_its_payload(
    mqtt_url: str, make_link: Callable[..., MqttLink], mqtt_probe: Callable[[str], MqttProbe]
) -> None:
    prefix, link, probe = unique_prefix(), make_link(mqtt_url), mqtt_probe(mqtt_url)
    probe.subscribe(f"{prefix}/+/action")
    probe.subscribe(f"{prefix}/+/stop")
    actions = ["encouragement", "waving", "proposition"] * 7
    for step, action in enumerate(actions):
        link.publish_action(prefix, "s1", step=step, action=action, proposal_id=f"p{step}")
    link.publish_stop(prefix, "s1", reason="end of the test", by="ann")

    (stop,) = probe.wait_for(1, topic(prefix, "s1", "stop"))
    # The stop went out last on the same connection: anything sent twice would have come before it.
    assert probe.payloads(topic(prefix, "s1", "action")) == [
        {"step": step, "action": action, "proposal_id": f"p{step}"} for step, action in enumerate(actions)
    ]
    assert stop["reason"] == "end of the test" and stop["by"] == "ann"
    assert stop["at"].endswith("+00:00")


def test_an_unknown_action_is_refused_before_anything_is_sent(
    mqtt_url: str, make_link: Callable[..., MqttLink]
) -> None:
    with pytest.raises(ValueError, match="unknown action 'dance'"):
        make_link(mqtt_url).publish_action("sparc", "s1", step=1, action="dance", proposal_id="p")


def test_done_and_observations_of_followed_sessions_reach_on_message(
    mqtt_url: str, make_link: Callable[..., MqttLink], mqtt_probe: Callable[[str], MqttProbe], heard: Heard
) -> None:
    prefix, link, probe = f"{unique_prefix()}/lab", make_link(mqtt_url), mqtt_probe(mqtt_url)
    link.follow(prefix, "s1")
    link.follow(prefix, "s2")
    probe.publish(topic(prefix, "s3", "done"), {"step": 9, "status": "done"})  # not followed
    probe.publish(topic(prefix, "s1", "done"), {"step": 1, "status": "failed", "detail": "arm stuck"})
    state = {"performance": 0.2, "engagement": 0.9, "motivation": 0.5, "coder": "rater 2"}
    probe.publish(topic(prefix, "s2", "observation"), state)

    assert heard.message() == Incoming(
        "done", prefix, "s1", {"step": 1, "status": "failed", "detail": "arm stuck"}, None
    )
    assert heard.message() == Incoming("observation", prefix, "s2", state, None)

    link.unfollow(prefix, "s1")
    probe.publish(topic(prefix, "s1", "done"), {"step": 2, "status": "done"})  # no longer followed
    probe.publish(topic(prefix, "s2", "done"), {"step": 1, "status": "done"})
    assert heard.message().session_id == "s2"  # the s1 message, sent before it, never came
    assert heard.messages.empty()


@pytest.mark.parametrize(
    ("body", "error"),
    [
        (b"not json", "payload is not JSON"),
        (b"[1, 2]", "payload is JSON list, not an object"),
        (b"\xff\xfe", "payload is not UTF-8"),
    ],
)
def test_a_payload_that_is_not_a_json_object_arrives_with_an_error(
    mqtt_url: str,
    make_link: Callable[..., MqttLink],
    mqtt_probe: Callable[[str], MqttProbe],
    heard: Heard,
    body: bytes,
    error: str,
) -> None:
    prefix, link, probe = unique_prefix(), make_link(mqtt_url), mqtt_probe(mqtt_url)
    link.follow(prefix, "s1")
    probe.publish_raw(topic(prefix, "s1", "observation"), body)
    got = heard.message()
    assert (got.kind, got.session_id, got.payload) == ("observation", "s1", None)
    assert got.error is not None and got.error.startswith(error)


def test_publishing_to_a_stopped_broker_raises_at_once(
    own_broker: OwnBroker, make_link: Callable[..., MqttLink], heard: Heard
) -> None:
    link = make_link(own_broker.url, ack_timeout_s=1.0)
    assert heard.up_or_down() is True
    own_broker.stop()
    assert heard.up_or_down() is False and not link.connected
    began = time.monotonic()
    with pytest.raises(RobotUnreachable, match="not connected"):
        link.publish_action("sparc", "s1", step=1, action="waving", proposal_id="p1")
    with pytest.raises(RobotUnreachable):
        link.publish_stop("sparc", "s1", reason="emergency", by=None)
    assert time.monotonic() - began < 1.0


def test_an_unacknowledged_publish_raises_within_the_ack_timeout(
    own_broker: OwnBroker, make_link: Callable[..., MqttLink], heard: Heard
) -> None:
    link = make_link(own_broker.url, ack_timeout_s=1.0)
    own_broker.pause()  # the connection stays open; no PUBACK comes
    began = time.monotonic()
    with pytest.raises(RobotUnreachable, match="not acknowledged within 1 s"):
        link.publish_action("sparc", "s1", step=1, action="waving", proposal_id="p1")
    assert 1.0 <= time.monotonic() - began < 2.0
    assert [heard.up_or_down(), heard.up_or_down()] == [True, False]  # the link dropped that client
    own_broker.resume()
    assert heard.up_or_down() is True  # and a fresh one connected
    link.publish_action("sparc", "s1", step=2, action="waving", proposal_id="p2")


def test_the_link_reconnects_and_subscribes_again_when_the_broker_comes_back(
    own_broker: OwnBroker,
    make_link: Callable[..., MqttLink],
    mqtt_probe: Callable[[str], MqttProbe],
    heard: Heard,
) -> None:
    link = make_link(own_broker.url)
    link.follow("sparc", "s1")
    assert heard.up_or_down() is True
    own_broker.stop()
    assert heard.up_or_down() is False
    own_broker.start()
    assert heard.up_or_down() is True and link.connected  # True only once subscribed again

    probe = mqtt_probe(own_broker.url)
    probe.subscribe("sparc/s1/action")
    probe.publish("sparc/s1/done", {"step": 4, "status": "done"})
    assert heard.message() == Incoming("done", "sparc", "s1", {"step": 4, "status": "done"}, None)
    link.publish_action("sparc", "s1", step=5, action="proposition", proposal_id="p5")
    assert probe.wait_for(1) == [{"step": 5, "action": "proposition", "proposal_id": "p5"}]


def test_sessions_that_name_the_same_broker_share_one_link(mqtt_url: str) -> None:
    ups: queue.Queue[tuple[str, bool]] = queue.Queue()
    links = MqttLinks(on_message=lambda _m: None, on_connection=lambda url, up: ups.put((url, up)))
    try:
        host, port = parse_broker(mqtt_url)
        one = links.link(f"mqtt://{host}:{port}")
        assert links.link(f"mqtt://{host}:{port}/") is one
        assert ups.get(timeout=WAIT_S) == (f"mqtt://{host}:{port}", True)
        with pytest.raises(BrokerUrlError):
            links.link("http://example.org")
    finally:
        links.close()
    assert not one.connected


@pytest.mark.parametrize(
    ("url", "address"),
    [
        ("mqtt://127.0.0.1", ("127.0.0.1", 1883)),
        ("mqtt://broker.lab:1884", ("broker.lab", 1884)),
        ("mqtt://localhost:1883/", ("localhost", 1883)),
        ("mqtt://[::1]:1999", ("::1", 1999)),
        (" mqtt://robot ", ("robot", 1883)),
    ],
)
def test_a_broker_url_gives_its_host_and_port(url: str, address: tuple[str, int]) -> None:
    assert parse_broker(url) == address


@pytest.mark.parametrize(
    ("url", "says"),
    [
        ("tcp://127.0.0.1:1883", "got 'tcp://'"),
        ("mqtts://127.0.0.1", "got 'mqtts://'"),
        ("127.0.0.1:1883", "expected mqtt://host"),
        ("mqtt://", "no host"),
        ("mqtt://:1883", "no host"),
        ("mqtt://h:0", "1..65535"),
        ("mqtt://h:70000", "1..65535"),
        ("mqtt://h:port", "1..65535"),
        ("mqtt://user:secret@h", "user names and passwords are not supported"),
        ("mqtt://h/robots", "a path, query or fragment is not supported"),
        ("mqtt://h?x=1", "a path, query or fragment is not supported"),
    ],
)
def test_a_bad_broker_url_says_what_is_wrong(url: str, says: str) -> None:
    with pytest.raises(BrokerUrlError, match=says.replace("?", r"\?")):
        parse_broker(url)


def test_topics_are_made_in_one_place_and_refuse_what_mqtt_cannot_carry() -> None:
    assert topic("sparc", "s-1", "action") == "sparc/s-1/action"
    assert topic("lab/sparc", "s1", "observation") == "lab/sparc/s1/observation"
    for prefix, session in [
        ("", "s"),
        ("a/+", "s"),
        ("#", "s"),
        ("a//b", "s"),
        ("sparc", "a/b"),
        ("sparc", ""),
    ]:
        with pytest.raises(ValueError):
            topic(prefix, session, "done")
