"""Shared fixtures for the vehicle node tests: a node and a ground station talking through real
encoded MAVLink bytes (pytest uses --import-mode=importlib, so helpers are fixtures)."""

from __future__ import annotations

from typing import Any

import pytest

from protocol.codec import Codec
from protocol.dialect import mavlink_module
from vehicle_sim.node import VehicleNode
from mission.scenario import load_scenario

GCS_SYSID, GCS_COMPID = 255, 190


class Wire:
    """A ground station (255:190) connected to a node: every message crosses as bytes."""

    def __init__(self, node: VehicleNode) -> None:
        self.node = node
        self.m = node.m
        self.gcs = Codec(GCS_SYSID, GCS_COMPID)
        self.vehicle_rx = Codec(200, 1)  # decodes what the GCS sends (sysid is irrelevant)
        self.vehicle_tx = Codec(node.sysid, 1)
        self.gcs_rx = Codec(254, 1)

    def _to_gcs(self, messages: list[Any]) -> list[Any]:
        data = b"".join(self.vehicle_tx.encode(msg) for msg in messages)
        out = self.gcs_rx.feed(data, end_of_packet=True)
        assert len(out) == len(messages)
        return out

    def send(self, msg: Any, t_s: float | None = None) -> list[Any]:
        """GCS -> node; returns the node's answers as the GCS decodes them."""
        (received,) = self.vehicle_rx.feed(self.gcs.encode(msg), end_of_packet=True)
        answers = self.node.handle(received, self.node.time_s if t_s is None else t_s)
        return self._to_gcs(answers)

    def step(self, t_s: float) -> list[Any]:
        return self._to_gcs(self.node.step(t_s))

    def command_long(self, command: int, *params: float, target: int | None = None) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        sysid = self.node.sysid if target is None else target
        return self.m.MAVLink_command_long_message(sysid, 1, command, 0, *p)

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float,
                    x: int, y: int, z: float) -> Any:
        return self.m.MAVLink_command_int_message(self.node.sysid, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)

    def ack(self, msg: Any) -> Any:
        answers = self.send(msg)
        acks = [a for a in answers if a.get_msgId() == self.m.MAVLINK_MSG_ID_COMMAND_ACK]
        assert len(acks) == 1, answers
        return acks[0]


@pytest.fixture(scope="session")
def scenario():
    return load_scenario()


@pytest.fixture(scope="session")
def mav():
    return mavlink_module()


@pytest.fixture
def node(scenario, mav) -> VehicleNode:
    return VehicleNode(2, scenario, 11, mav)


@pytest.fixture
def wire(node) -> Wire:
    return Wire(node)
