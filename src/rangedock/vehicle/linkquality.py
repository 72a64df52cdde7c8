"""What the link's measured loss and latency mean for the docking loop: the flight report's ``link``
block and its warnings.

The loop commands once per control period T on the freshest position sample it has (the
odometry streamed at ``stream_rate`` on the vehicle's clock). Two things a bad link does to it,
each warned about in the flight's JSON, its log and on stderr when it passes what the period
bears:

* **latency**: a command computed from a sample reaches the vehicle one round trip after the
  sample was taken (the sample's way down, the command's way up: the TIMESYNC round trip, on
  the vehicle's clock). Past one period, every command acts on a later period than the one it
  was computed for.
* **loss**: a period goes without any fresh sample with probability ``loss ** (stream_rate T)``
  (independent losses): past 1 %, the loop misses ticks often (each missed tick is counted in
  ``missed_periods``; the freshest sample serves the next one).

Neither stops the flight: the navigator reads the displacement the vehicle really made, and the
heartbeat failsafe is unchanged.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from typing import Any

__all__ = ["link_report", "describe_link", "link_warnings", "measured", "SequenceLoss", "RoundTrips",
           "MISSED_PERIOD_BOUND", "SYNC_INTERVAL"]

#: The share of periods without a fresh sample past which the loss is warned about.
MISSED_PERIOD_BOUND = 0.01

_log = logging.getLogger("rangedock.vehicle.link")
#: Vehicle seconds between two TIMESYNC requests (the round-trip estimate), and the answers kept.
SYNC_INTERVAL = 1.0
ROUND_TRIP_SAMPLES = 60


class SequenceLoss:
    """The share of messages lost on the way, per sender, from the MAVLink sequence numbers (as a
    ground station shows a link's quality).

    Each sender (system, component) numbers its messages 0-255 on a link; a step of n > 1
    between consecutive numbers means n - 1 were lost. A number up to 128 behind the last one is
    a late message (a link that reorders), counted as received and no longer as lost; the same
    number again is a duplicate, ignored.
    """

    def __init__(self) -> None:
        self._last: dict[tuple[int, int], int] = {}
        self.expected: dict[tuple[int, int], int] = {}
        self.received: dict[tuple[int, int], int] = {}

    def update(self, sender: tuple[int, int], seq: int) -> None:
        last = self._last.get(sender)
        if last is None:
            self._last[sender] = seq
            self.expected[sender] = self.received[sender] = 1
            return
        step = (seq - last) % 256
        if step == 0:
            return
        if step < 128:
            self._last[sender] = seq
            self.expected[sender] += step
        self.received[sender] = min(self.received[sender] + 1, self.expected[sender])

    def lost(self, sender: tuple[int, int]) -> int:
        return self.expected.get(sender, 0) - self.received.get(sender, 0)

    def loss(self, sender: tuple[int, int]) -> float:
        """Lost / expected for ``sender`` (nan before its second message)."""
        n = self.expected.get(sender, 0)
        return self.lost(sender) / n if n > 1 else math.nan


class RoundTrips:
    """The round trip on the vehicle's clock, from TIMESYNC.

    Each request carries in ``ts1`` the vehicle time we have seen last [ns]; the autopilot (ArduPilot
    answers every request whose ``tc1`` is 0) sends back ``ts1`` with ``tc1``, its time at receipt
    [ns]. ``tc1 - ts1`` is then our request's way up plus the way down of the message that told us
    the vehicle's time: the round trip a command makes after the sample it was computed from.
    """

    def __init__(self) -> None:
        self.samples: deque[float] = deque(maxlen=ROUND_TRIP_SAMPLES)
        self._sent: dict[int, float] = {}
        self._last = -math.inf

    def request(self, vehicle_time: float) -> int | None:
        """The ``ts1`` of a request due at ``vehicle_time`` (one a :data:`SYNC_INTERVAL`), or None."""
        if not math.isfinite(vehicle_time) or vehicle_time - self._last < SYNC_INTERVAL:
            return None
        self._last = vehicle_time
        ts1 = int(round(vehicle_time * 1000.0)) * 1_000_000 + 255  # ms of vehicle time, tagged as ours
        self._sent[ts1] = vehicle_time
        if len(self._sent) > 32:
            self._sent.pop(next(iter(self._sent)))
        return ts1

    def answer(self, tc1: int, ts1: int) -> None:
        sent = self._sent.pop(ts1, None) if tc1 != 0 else None
        if sent is not None and 0.0 <= tc1 / 1e9 - sent < 60.0:
            self.samples.append(tc1 / 1e9 - sent)

    def median(self) -> float:
        s = sorted(self.samples)
        return s[len(s) // 2] if s else math.nan


def measured(link: Any) -> dict[str, Any]:
    """A :class:`~rangedock.vehicle.link.MavlinkLink`'s measured quality: the loss of the autopilot's
    messages (and of every sender's), the median and largest round trip, the signing counters."""
    me = (link.target_system, link.target_component)
    seq, rtt = link.sequence, link.round_trips
    return {
        "loss": seq.loss(me), "messages_expected": seq.expected.get(me, 0), "messages_lost": seq.lost(me),
        "loss_by_sender": {f"{a}/{b}": seq.loss((a, b)) for a, b in sorted(seq.expected)},
        "round_trip_s": rtt.median(), "round_trip_max_s": max(rtt.samples, default=math.nan),
        "round_trips": len(rtt.samples), "signing": link.signing, "vehicle_signs": link.vehicle_signs,
        "signature_rejections": dict(link.frames.signature_rejections),
    }




def _finite(x: Any) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def link_warnings(quality: dict[str, Any], period: float, stream_rate: float) -> list[str]:
    """The warnings the measured ``quality`` (:meth:`~rangedock.vehicle.contract.MessageLink.link_quality`)
    earns with control period ``period`` [s] and odometry at ``stream_rate`` [Hz]."""
    out = []
    rtt = _finite(quality.get("round_trip_s"))
    if rtt is not None and rtt > period:
        out.append(f"the round trip on the vehicle's clock is {rtt:.2f} s, longer than the control period "
                   f"{period:g} s: each command reaches the vehicle {rtt / period:.1f} periods after the position it "
                   "was computed from")
    loss = _finite(quality.get("loss"))
    per_period = stream_rate * period
    if loss is not None and loss > 0 and loss ** per_period > MISSED_PERIOD_BOUND:
        out.append(f"the link loses {100 * loss:.1f} % of the vehicle's messages: a period goes without a fresh "
                   f"position {100 * loss ** per_period:.1f} % of the time ({per_period:g} samples a period)")
    return out


def link_report(link: Any, period: float, stream_rate: float) -> tuple[dict[str, Any] | None, list[str]]:
    """The link's measured quality (finite numbers or None) and its warnings, each also logged (INFO,
    "warning: ...") on the ``rangedock.vehicle.link`` logger; (None, []) for a link that measures none."""
    try:
        quality = link.link_quality() if hasattr(link, "link_quality") else None
    except Exception:  # noqa: BLE001 - a report, at the flight's end: never a new failure
        quality = None
    if not quality:
        return None, []
    quality = {k: (_finite(v) if isinstance(v, float) else v) for k, v in quality.items()}
    quality["loss_by_sender"] = {k: _finite(v) for k, v in quality.get("loss_by_sender", {}).items()}
    rtt = quality.get("round_trip_s")
    quality["latency_s"] = None if rtt is None else rtt / 2.0
    warnings = link_warnings(quality, period, stream_rate)
    for w in warnings:
        _log.info("warning: %s", w)
    return quality, warnings


def describe_link(quality: dict[str, Any]) -> str:
    """One line: the loss (of how many messages), the round trip, the signing counters."""
    loss = quality.get("loss")
    parts = [f"loss {'n/a' if loss is None else f'{100 * loss:.1f} %'} of {quality.get('messages_expected', 0)} "
             "messages (sequence numbers)"]
    rtt = quality.get("round_trip_s")
    parts.append(f"round trip {'n/a' if rtt is None else f'{rtt:.3f} s'} ({quality.get('round_trips', 0)} TIMESYNC)")
    if quality.get("signing"):
        refused = quality.get("signature_rejections") or {}
        parts.append("signed; refused " + (", ".join(f"{n} {k}" for k, n in sorted(refused.items())) or "none"))
    return ", ".join(parts)
