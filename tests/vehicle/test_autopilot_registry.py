"""A user's flight stack: register_autopilot, the same registry style as estimators and sensor models."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import pytest

from rangedock.errors import LinkError, ParameterError
from rangedock.vehicle import autopilot as ap
from rangedock.vehicle.ardupilot import ArduPilot
from rangedock.vehicle.px4 import Px4


@pytest.fixture
def fresh() -> Iterator[None]:
    """What a test registers goes with it (registrations are process-wide)."""
    with ap._AUTOPILOTS.restored():
        yield


def _stack(name: str, autopilot_id: int) -> type[ap.Autopilot]:
    class Stack(ap.Autopilot):
        """A stack recognised by ``HEARTBEAT.autopilot == autopilot_id``; nothing else is needed here."""

        def __init__(self, link: Any) -> None:  # a scripted link: no MAVLink behind it
            self.link = link

        @classmethod
        def matches(cls, heartbeat: Any) -> bool:
            return heartbeat is not None and int(heartbeat.autopilot) == autopilot_id

        def mode_name(self, heartbeat: Any | None = None) -> str:
            return "MINE"

        def commanding_allowed(self, heartbeat: Any | None = None) -> bool:
            return True

        def request_streams(self, rate_hz: float) -> None: ...
        def prepare(self, *, origin: Any = None, timeout: float = 120.0) -> None: ...
        def enter_command_mode(self, *, timeout: float = 10.0) -> None: ...
        def arm(self, *, timeout: float = 90.0) -> None: ...
        def takeoff(self, height: float, *, timeout: float = 60.0) -> None: ...
        def land(self, *, timeout: float = 120.0) -> None: ...

    Stack.name = name
    return Stack


def _link(autopilot_id: int) -> SimpleNamespace:
    return SimpleNamespace(heartbeat=SimpleNamespace(autopilot=autopilot_id), connection="udpin:test")


def test_the_shipped_stacks_by_name() -> None:
    assert ap.autopilots() == {"ardupilot": ArduPilot, "px4": Px4}
    assert ap.STACK_MODULES == ("ardupilot", "px4")


def test_a_users_stack_by_name_and_by_heartbeat(fresh) -> None:
    mine = ap.register_autopilot(_stack("inav", 99))
    assert mine.name == "inav" and list(ap.autopilots()) == ["ardupilot", "px4", "inav"]
    by_name = ap.detect(_link(3), "inav")  # named: whatever the heartbeat says
    assert type(by_name) is mine
    by_heartbeat = ap.detect(_link(99))  # asked after the shipped ones, which do not match
    assert type(by_heartbeat) is mine and by_heartbeat.link.heartbeat.autopilot == 99


def test_a_name_is_registered_once(fresh) -> None:
    with pytest.raises(ParameterError, match=r"autopilot 'px4' is registered already \(as Px4\)"):
        ap.register_autopilot(_stack("px4", 98))
    assert ap.autopilots()["px4"] is Px4


def test_an_unknown_stack_lists_the_known_ones(fresh) -> None:
    with pytest.raises(LinkError, match="^unknown autopilot 'nosuch'; known: ardupilot, px4$"):
        ap.detect(_link(3), "nosuch")
    with pytest.raises(LinkError, match=r"HEARTBEAT.autopilot = 42\); known: ardupilot, px4"):
        ap.detect(_link(42))
