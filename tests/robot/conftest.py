"""Fixtures for the robot link: real brokers, the reference robot, a probe (tests/brokers.py)."""

from tests.brokers import mqtt_probe, mqtt_url, own_broker, reference_robot

__all__ = ["mqtt_probe", "mqtt_url", "own_broker", "reference_robot"]
