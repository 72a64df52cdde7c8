"""A lossy, late UDP link between ArduPilot SITL and rangedock: what a telemetry radio or Wi-Fi does.

SITL sends its MAVLink to the relay's vehicle port (``--serial0 udpclient:127.0.0.1:VEHICLE``);
the relay passes each datagram on to rangedock (listening: ``udpin:127.0.0.1:GROUND``) and
rangedock's back to SITL, each way dropping a datagram with probability ``loss`` (seeded) and
delaying the rest by a delay drawn uniformly from ``delay`` **seconds of vehicle time** (a radio's
latency is the vehicle's: a simulator at 10x lives ten times faster, so the wall delay is the
vehicle delay over the simulator's measured speed). Each direction keeps its order (a radio is a
serial link: a late datagram holds up the ones behind it), so the delay drawn is a lower bound of
the one a datagram gets.

The vehicle's clock is read from the datagrams on their way down (``time_boot_ms``, the first field
of ATTITUDE, LOCAL_POSITION_NED and GLOBAL_POSITION_INT), and the simulator's speed from it over the
last wall second; the vehicle's armed flag, mode and height too, for a test that asks how a flight
ended. Runs in a thread; everything on 127.0.0.1 (inside the test's network namespace).
"""

from __future__ import annotations

import random
import select
import socket
import struct
import threading
import time
from collections import deque
from typing import Any

#: Messages whose payload starts with time_boot_ms (uint32): ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT.
TIMED = frozenset({30, 32, 33})


def scan(data: bytes, state: dict[str, Any]) -> float | None:
    """The latest time_boot_ms [s] of a MAVLink 2 datagram's timed messages, or None; the autopilot's
    (1, 1) armed flag and mode (HEARTBEAT) and its height (-z of LOCAL_POSITION_NED) into ``state``."""
    i, found = 0, None
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        length, incompat = data[i + 1], data[i + 2]
        msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        payload = data[i + 10:i + 10 + length] + bytes(40)  # MAVLink 2 trims trailing zeros
        if msgid in TIMED and length >= 4:
            found = struct.unpack_from("<I", payload)[0] / 1000.0
        if data[i + 5] == 1 and data[i + 6] == 1:
            if msgid == 0:
                state["mode"], state["armed"] = struct.unpack_from("<I", payload)[0], bool(payload[6] & 128)
            elif msgid == 32:
                state["height_m"] = -struct.unpack_from("<f", payload, 12)[0]
        i += 10 + length + 2 + (13 if incompat & 0x01 else 0)
    return found


def commands_in(data: bytes) -> list[int]:
    """The MAV_CMD of each COMMAND_LONG (76) in a MAVLink 2 datagram."""
    i, out = 0, []
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        length, incompat = data[i + 1], data[i + 2]
        if data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16 == 76:
            payload = data[i + 10:i + 10 + length] + bytes(40)
            out.append(struct.unpack_from("<H", payload, 28)[0])
        i += 10 + length + 2 + (13 if incompat & 0x01 else 0)
    return out


class Direction:
    """One way of the link: its losses and delays, and the counts."""

    def __init__(self, loss: float, delay: tuple[float, float], seed: int) -> None:
        self.loss, self.delay = loss, delay
        self.rng = random.Random(seed)
        self.queue: deque[tuple[float, float, bytes]] = deque()  # (wall time due, arrival, datagram), in order
        self.received = self.dropped = self.sent = 0
        #: MAV_CMD -> how many more datagrams carrying it to drop (a command the radio keeps losing)
        self.drop_commands: dict[int, int] = {}
        self.commands_dropped: dict[int, int] = {}
        self.delays: list[float] = []  # the vehicle-time delay each datagram got (its wall delay x the speed)
        self._last_due = 0.0

    def take(self, data: bytes, now: float, speed: float) -> None:
        self.received += 1
        hit = [c for c in commands_in(data) if self.drop_commands.get(c, 0) > 0] if self.drop_commands else []
        for c in hit:
            self.drop_commands[c] -= 1
            self.commands_dropped[c] = self.commands_dropped.get(c, 0) + 1
        if hit or self.rng.random() < self.loss:
            self.dropped += 1
            return
        due = max(now + self.rng.uniform(*self.delay) / speed, self._last_due)
        self._last_due = due
        self.queue.append((due, now, data))

    def stats(self) -> dict[str, Any]:
        d = sorted(self.delays)
        q = (lambda f: d[min(int(f * len(d)), len(d) - 1)]) if d else (lambda f: None)
        return {"received": self.received, "dropped": self.dropped, "sent": self.sent,
                "commands_dropped": {str(k): v for k, v in self.commands_dropped.items()},
                "loss": self.dropped / self.received if self.received else None,
                "delay_vehicle_s": {"p05": q(0.05), "median": q(0.5), "p95": q(0.95), "max": d[-1] if d else None}}


class UdpRelay(threading.Thread):
    """The relay (see the module docstring): ``vehicle_port`` where SITL sends, ``ground_port`` where
    rangedock listens; ``loss`` and ``delay`` (vehicle seconds, low and high) each way."""

    def __init__(self, vehicle_port: int, ground_port: int, *, loss: float = 0.0,
                 delay: tuple[float, float] = (0.0, 0.0), seed: int = 0, speed_hint: float = 10.0) -> None:
        super().__init__(daemon=True)
        self.down = Direction(loss, delay, seed)  # vehicle -> rangedock
        self.up = Direction(loss, delay, seed + 1)  # rangedock -> vehicle
        self.vehicle_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_sock.bind(("127.0.0.1", vehicle_port))
        self.ground_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ground_sock.bind(("127.0.0.1", 0))
        self.ground = ("127.0.0.1", ground_port)
        self.vehicle: tuple[str, int] | None = None
        self.vehicle_time = float("nan")
        #: the autopilot's latest armed flag, mode and height, as they pass on the way down
        self.state: dict[str, Any] = {}
        self.speed = speed_hint
        self._clock: deque[tuple[float, float]] = deque()  # (wall, vehicle) over the last wall second
        self.running = True
        self.inject: list[tuple[str, bytes]] = []  # ("up" or "down", datagram) sent at once, outside the loss
        self._lock = threading.Lock()

    def _clock_sample(self, wall: float, vt: float) -> None:
        self.vehicle_time = vt
        self._clock.append((wall, vt))
        while self._clock and wall - self._clock[0][0] > 1.0:
            self._clock.popleft()
        (w0, v0) = self._clock[0]
        if wall - w0 > 0.2 and vt > v0:
            self.speed = (vt - v0) / (wall - w0)

    def send_now(self, direction: str, data: bytes) -> None:
        """A datagram put on the link at once (a forger on the bus), outside the loss and the delay."""
        with self._lock:
            self.inject.append((direction, data))

    def run(self) -> None:
        socks = [self.vehicle_sock, self.ground_sock]
        while self.running:
            now = time.monotonic()
            due = [q.queue[0][0] for q in (self.down, self.up) if q.queue]
            wait = max(0.0, min(due) - now) if due else 0.05
            try:
                readable, _, _ = select.select(socks, [], [], min(wait, 0.05))
            except (OSError, ValueError):
                return
            now = time.monotonic()
            for sock in readable:
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:
                    continue
                if sock is self.vehicle_sock:
                    self.vehicle = addr
                    vt = scan(data, self.state)
                    if vt is not None:
                        self._clock_sample(now, vt)
                    self.down.take(data, now, self.speed)
                else:
                    self.up.take(data, now, self.speed)
            with self._lock:
                injected, self.inject = self.inject, []
            for direction, data in injected:
                self._send(direction, data)
            for name, q in (("down", self.down), ("up", self.up)):
                while q.queue and q.queue[0][0] <= now:
                    _, arrival, data = q.queue.popleft()
                    if self._send(name, data):
                        q.sent += 1
                        q.delays.append((time.monotonic() - arrival) * self.speed)

    def _send(self, direction: str, data: bytes) -> bool:
        try:
            if direction == "down":
                self.ground_sock.sendto(data, self.ground)
            elif self.vehicle is not None:  # from the port SITL sends to: its socket takes no other
                self.vehicle_sock.sendto(data, self.vehicle)
            else:
                return False
        except OSError:  # rangedock not listening (yet, or any more): the datagram is lost, as on a radio
            return False
        return True

    def stop(self) -> dict[str, Any]:
        self.running = False
        self.join(2.0)
        for s in (self.vehicle_sock, self.ground_sock):
            s.close()
        return {"down": self.down.stats(), "up": self.up.stats(), "speed": self.speed, "vehicle": dict(self.state),
                "loss": self.down.loss, "delay_vehicle_s": list(self.down.delay)}
