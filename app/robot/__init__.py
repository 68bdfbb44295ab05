"""The robot's side of a session over MQTT: actions out, answers and sensor readings in."""

from app.robot.mqtt import (
    KINDS,
    BrokerUrlError,
    Incoming,
    MqttLink,
    MqttLinks,
    RobotUnreachable,
    parse_broker,
    topic,
)

__all__ = [
    "KINDS",
    "BrokerUrlError",
    "Incoming",
    "MqttLink",
    "MqttLinks",
    "RobotUnreachable",
    "parse_broker",
    "topic",
]
