import numpy as np
import pytest

import rangedock as rd
from rangedock.sim.sensors import SensorChain


@pytest.fixture(scope="module")
def fig2d():
    return rd.load_scenario("fig2d")


@pytest.fixture(scope="module")
def journal_moving_ideal():
    """The journal's moving landmark without sensor noise."""
    sc = rd.load_scenario("journal_3d_noisy")
    return sc.replace(range_sensor=SensorChain(), odometry_sensor=SensorChain(), duration=300.0)


def final_error(tr, seconds=10.0):
    tail = tr.t >= tr.t[-1] - seconds
    return float(np.max(np.linalg.norm(tr.error[tail], axis=1)))


def orbit(n=6000, m=2, period=0.1):
    """q_k of a vehicle on a wobbling orbit of radius 8-12 m around a static landmark."""
    k = np.arange(n + 1)
    w = 2 * np.pi / 600
    radius = 10 + 2 * np.sin(2 * np.pi * k / 170)
    q = np.column_stack([radius * np.cos(w * k), radius * np.sin(w * k)])
    if m == 3:
        q = np.column_stack([q, 3 * np.sin(2 * np.pi * k / 230)])
    return q


def feed_orbit(est, bias=0.0, n=6000, m=2, rng=None, range_std=0.0, outliers=()):
    """Drive an estimator directly (no navigator) along :func:`orbit`; return the final true q."""
    q = orbit(n, m)
    r = np.linalg.norm(q, axis=1) + bias
    if rng is not None:
        r = r + range_std * rng.standard_normal(r.shape)
    for k in outliers:
        r[k] += 300.0
    est.reset(np.zeros(m))
    est.initialize(r[0])
    last, acc, steps = r[0], np.zeros(m), 0
    for k in range(1, n + 1):
        acc = acc + (q[k] - q[k - 1])
        steps += 1
        if est.update(r[k], last, acc, steps).accepted:
            last, acc, steps = r[k], np.zeros(m), 0
    return q[-1] - acc


@pytest.fixture
def feed():
    return feed_orbit
