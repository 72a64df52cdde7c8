"""The link's measured quality: loss from sequence numbers (with wrap-around, late and repeated
messages), the round trip from TIMESYNC on the vehicle's clock, and when they earn a warning."""

from __future__ import annotations

import math
import random

import pytest

from rangedock.vehicle.linkquality import RoundTrips, SequenceLoss, describe_link, link_warnings


@pytest.mark.parametrize("p", [0.0, 0.1, 0.2, 0.3])
def test_the_loss_from_sequence_numbers_is_the_share_dropped(p: float) -> None:
    rng = random.Random(3)
    seq = SequenceLoss()
    sent = 20000
    kept = [i % 256 for i in range(sent) if i == 0 or rng.random() >= p]
    for s in kept:
        seq.update((1, 1), s)
    me = (1, 1)
    assert seq.loss(me) == pytest.approx(p, abs=0.01)
    assert seq.lost(me) == seq.expected[me] - len(kept)


def test_late_and_repeated_messages_are_not_losses_and_senders_are_apart() -> None:
    seq = SequenceLoss()
    for s in (250, 251, 253, 252, 254, 254, 255, 0, 1):  # 252 late, 254 twice, a wrap
        seq.update((1, 1), s)
    assert seq.expected[(1, 1)] == 8 and seq.lost((1, 1)) == 0 and seq.loss((1, 1)) == 0.0
    seq.update((1, 191), 7)
    assert math.isnan(seq.loss((1, 191)))  # one message: no step yet
    seq.update((1, 191), 10)
    assert seq.loss((1, 191)) == pytest.approx(2 / 4) and seq.loss((1, 1)) == 0.0


def test_the_round_trip_is_measured_on_the_vehicles_clock() -> None:
    rt = RoundTrips()
    assert rt.request(math.nan) is None
    ts1 = rt.request(100.0)
    assert ts1 is not None and rt.request(100.5) is None  # one a vehicle second
    rt.answer(int(100.42e9), ts1)  # the vehicle got it 0.42 s (its time) after our latest view of its clock
    rt.answer(int(101e9), ts1)  # answered twice: counted once
    rt.answer(0, rt.request(101.0) or 0)  # a request of its own (tc1 0): not an answer
    assert list(rt.samples) == [pytest.approx(0.42, abs=1e-3)] and rt.median() == pytest.approx(0.42, abs=1e-3)


def test_warnings_come_past_what_the_period_bears() -> None:
    calm = {"loss": 0.1, "round_trip_s": 0.05, "messages_expected": 1000, "round_trips": 30}
    assert link_warnings(calm, 0.1, 50.0) == []
    late = dict(calm, round_trip_s=0.4)
    (w,) = link_warnings(late, 0.1, 50.0)
    assert "round trip" in w and "0.40 s" in w and "4.0 periods" in w
    lossy = dict(calm, loss=0.45)  # 0.45^5 = 1.8 % of the periods without a sample
    (w,) = link_warnings(lossy, 0.1, 50.0)
    assert "45.0 %" in w and "1.8 %" in w
    assert link_warnings(dict(calm, loss=0.3), 0.1, 50.0) == []  # 0.3^5 = 0.24 %
    assert "loss 10.0 % of 1000" in describe_link(calm)
