"""The compiled (numba) cores of paper, ekf and recommended equal the Python estimators.

Each case drives the Python estimator in the loop (``rangedock.simulate``, a replay of a real
recording, or a feed of readings) and gives the compiled core the very same calls; after every
call the estimates agree to 1e-9 relative to the distance (1e-9 m at 1 m), the accepted flags
are identical and the biases agree. Where the Python estimator is itself ill-conditioned (a
second Python copy whose ranges are one ulp longer, or shorter, moves by more than 1e-10: an
early ill-conditioned fit of real ranges, a drifting EKF from a wrong start) the bound is ten times that
self-sensitivity instead: no implementation with a different order of floating-point sums
(numpy's BLAS, say) can do better there. docs/estimators.md ("Compiled cores") has the numbers.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("numba")

import rangedock as rd  # noqa: E402
from rangedock.errors import ParameterError  # noqa: E402
from rangedock.estimators import (  # noqa: E402
    RECOMMENDED_INFO_OPTIONS,  # noqa: E402
    RECOMMENDED_OPTIONS,
    Estimator,
    InformationEstimator,
    PaperEstimator,
    by_name,
)
from rangedock.estimators.compiled import (  # noqa: E402
    CODES,
    INITIALIZE,
    RESET,
    UPDATE,
    CompiledEstimator,
    est_replay,
    layout,
)
from rangedock.estimators.compiled import slots as C  # noqa: E402
from rangedock.estimators.compiled.slots import EREANCH, N  # noqa: E402
from rangedock.io.logs import read_log  # noqa: E402
from rangedock.replay import prepare_replay, replay, replay_params  # noqa: E402

LIAS = Path(__file__).resolve().parents[1] / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"
TOL = 1e-9


class _Ulp(Estimator):
    """An estimator fed every range one ulp longer (or shorter): how sensitive it is to rounding."""

    def __init__(self, inner: Estimator, factor: float | None = None) -> None:
        self.inner, self.name = inner, inner.name
        self.factor = _ULP if factor is None else factor

    @property
    def estimate(self):
        return self.inner.estimate

    @property
    def bias(self):
        return self.inner.bias

    def reset(self, initial_estimate):
        self.inner.reset(initial_estimate)

    def initialize(self, distance):
        self.inner.initialize(distance * self.factor)

    def update(self, distance, previous_distance, displacement, steps):
        f = self.factor
        return self.inner.update(distance * f, previous_distance * f, displacement, steps)


_ULP = 1.0 + 2.0**-52
_ULP_DOWN = 1.0 - 2.0**-52  # one to two ulps shorter


class Twin(Estimator):
    """Drives a Python estimator, its compiled twin and one-ulp copies with the same calls.

    ``ulp`` is fed ranges one ulp longer, ``ulp_down`` one ulp shorter: one sample of the
    rounding can miss how sensitive an ill-conditioned solve is (on the LIAS slice, anchor 5,
    the longer copy moves by 1.2e-7, the shorter by 1.3e-6), so the self-gap is the larger.
    """

    def __init__(self, python: Estimator, compiled: CompiledEstimator, ulp: Estimator | None = None,
                 ulp_down: Estimator | None = None, perturb: float | None = None) -> None:
        self.py, self.c, self.name = python, compiled, python.name
        up, down = (_ULP, _ULP_DOWN) if perturb is None else (1.0 + perturb, 1.0 - perturb)
        self.ulps = [_Ulp(e, f) for e, f in ((ulp, up), (ulp_down, down)) if e is not None]
        self.gap = 0.0  # max |q_py - q_c| / max(1, |q_py|)
        self.bias_gap = 0.0
        self.self_gap = 0.0  # the same between the Python estimator and its one-ulp copy
        self.flag_mismatches = 0
        self.updates = 0
        self.accepted = 0

    @property
    def estimate(self):
        return self.py.estimate

    @property
    def bias(self):
        return self.py.bias

    def _compare(self) -> None:
        q, qc = self.py.estimate, self.c.estimate
        scale = max(1.0, float(np.linalg.norm(q)))
        self.gap = max(self.gap, float(np.max(np.abs(q - qc))) / scale)
        self.bias_gap = max(self.bias_gap, abs(self.py.bias - self.c.bias) / scale)
        for u in self.ulps:
            self.self_gap = max(self.self_gap, float(np.max(np.abs(q - u.estimate))) / scale,
                                abs(self.py.bias - u.bias) / scale)

    def reset(self, initial_estimate):
        for e in self._all():
            e.reset(initial_estimate)
        self._compare()

    def _all(self):
        return [self.py, self.c, *self.ulps]

    def initialize(self, distance):
        for e in self._all():
            e.initialize(distance)
        self._compare()

    def update(self, distance, previous_distance, displacement, steps):
        a = self.py.update(distance, previous_distance, displacement, steps)
        b = self.c.update(distance, previous_distance, displacement, steps)
        for u in self.ulps:
            u.update(distance, previous_distance, displacement, steps)
        self.updates += 1
        self.accepted += int(a.accepted)
        self.flag_mismatches += int(a.accepted != b.accepted)
        self._compare()
        return a


def twin(name, params, capacity=None, perturb=None, ulps=True, **options):
    """The twins of estimator ``name``, with the one-ulp copies or (``ulps=False``) without."""
    copies = (by_name(name, params, **options), by_name(name, params, **options)) if ulps else (None, None)
    return Twin(by_name(name, params, **options), CompiledEstimator(by_name(name, params, **options), capacity),
                *copies, perturb=perturb)


def assert_twins(tw: Twin, min_updates: int) -> None:
    assert tw.updates >= min_updates
    assert tw.flag_mismatches == 0
    bound = TOL if tw.self_gap <= 0.1 * TOL else 10 * tw.self_gap
    assert tw.gap <= bound, f"estimates differ by {tw.gap:.3g} (relative; Python's one-ulp self-gap {tw.self_gap:.3g})"
    assert tw.bias_gap <= bound


def agree(make, drive, min_updates: int) -> Twin:
    """``drive(make(ulps))`` and :func:`assert_twins` on it, paying for the one-ulp copies only when
    they can matter: the bound is never below TOL, so twins within TOL pass whatever Python's
    self-gap; beyond it the same run is made again with the copies (the runs are deterministic
    and the copies do not steer them, so they see the very calls of the first) and judged by
    it. The verdict is that of one run with the copies, at a third of the Python work, but for
    a copy that would raise on its perturbed ranges: it is not run when the twins agree (none
    raised in these tests while every case ran its copies)."""
    tw = make(False)
    drive(tw)
    if tw.gap > TOL or tw.bias_gap > TOL:
        tw = make(True)
        drive(tw)
    assert_twins(tw, min_updates)
    return tw


@pytest.mark.parametrize(
    ("scenario", "name"),
    [
        ("fig2d", "paper"),
        ("fig2d", "ekf"),
        ("fig2d", "recommended"),
        ("journal_3d_ideal", "ekf"),
        ("journal_3d_ideal", "recommended"),
        ("fig2d_realistic", "ekf"),
        # ("fig2d_realistic", "recommended") and ("fig3", "recommended"): the very runs of the two
        # window tests below, which make the same assertions and more
        ("journal_3d_noisy", "recommended"),
        ("fig3", "ekf"),
        ("journal_relative", "ekf"),
        ("journal_relative", "recommended"),
    ],
)
def test_compiled_core_equals_the_python_estimator_in_the_loop(scenario, name):
    """Per call, to 1e-9 or ten times Python's own sensitivity. On the noisy moving landmark
    recommended's windowed constant-velocity fits are chaotic: a Python copy fed ranges 1e-12
    longer parts from it by a good part of the distance within the run, and the compiled core's
    other order of sums in those ill-conditioned solves (1e-12 relative, not an ulp of the
    inputs) does the same; there the sensitivity is measured with a 1e-12 perturbation."""
    sc = rd.load_scenario(scenario)
    chaotic = (scenario, name) == ("journal_3d_noisy", "recommended")
    agree(lambda ulps: twin(name, sc.params, perturb=1e-12 if chaotic else None, ulps=ulps),
          lambda tw: rd.simulate(sc, estimator=tw), 1000)


def _record(tw: Twin, flags) -> list:
    """After every call of the twins, append flags() (of both implementations) to the list returned."""
    out: list = []
    compare = tw._compare

    def spy():
        compare()
        out.append(flags())

    tw._compare = spy
    return out


def test_the_moving_landmark_windows_agree_exactly_without_noise():
    """fig3, the paper's drifting landmark with ideal sensors: recommended declares it moving and
    publishes its windowed constant-velocity fit, in both implementations alike, at the same
    readings and to within the Python estimator's own sensitivity (``assert_twins``: a copy fed
    ranges one ulp off moves by up to 6e-9 here, through the first, ill-conditioned solves of
    the windows published before the landmark is declared moving)."""
    sc = rd.load_scenario("fig3")

    def drive(tw):
        tw.flags = _record(tw, lambda: (tw.py.model == "moving" and tw.py.using_fit,
                                        tw.c.state[C.MODEL] == 2.0 and tw.c.state[C.USEFIT] == 1.0))
        rd.simulate(sc, estimator=tw)

    tw = twin("recommended", sc.params)  # the copies whatever the gap: the last bound is on their self-gap
    drive(tw)
    assert_twins(tw, 1000)
    assert tw.gap <= max(TOL, 10 * tw.self_gap) <= 1e-7
    m = np.array(tw.flags)
    assert m[:, 0].mean() > 0.5 and np.array_equal(m[:, 0], m[:, 1])


def test_the_windows_published_while_the_landmark_is_static_agree():
    """fig2d_realistic: the odometry random-walks, so recommended publishes a constant-velocity
    window for about half the run while the landmark is static; both implementations publish the
    same window at the same readings, and agree per call as the loop test demands."""
    sc = rd.load_scenario("fig2d_realistic")

    def drive(tw):
        tw.flags = _record(tw, lambda: (
            tw.py.model != "moving" and tw.py._window_published() and tw.py.using_fit,
            tw.c.state[C.MODEL] != 2.0 and tw.c.state[C.CVPUB] == 1.0 and tw.c.state[C.USEFIT] == 1.0,
            tw.py.windows.best, int(tw.c.state[C.CVBEST])))
        rd.simulate(sc, estimator=tw)

    tw = agree(lambda ulps: twin("recommended", sc.params, ulps=ulps), drive, 1000)
    f = np.array(tw.flags)
    assert f[:, 0].mean() > 0.2 and np.array_equal(f[:, 0], f[:, 1]) and np.array_equal(f[:, 2], f[:, 3])


@pytest.mark.parametrize("scenario", ["journal_3d_noisy", "fig2d_realistic"])
def test_the_recommended_fallback_configuration_with_gate_bias_and_drift(scenario):
    """The EKF as recommended configures it (bias, drift state, 4-sigma gate, linear regime
    only): on the noisy moving landmark, and with gross outliers (gate refusals)."""
    sc = rd.load_scenario(scenario)
    tw = agree(lambda ulps: twin("ekf", sc.params, ulps=ulps, **RECOMMENDED_OPTIONS),
               lambda tw: rd.simulate(sc, estimator=tw), 1000)
    if scenario == "fig2d_realistic":
        assert tw.accepted < tw.updates  # the gate refused the outliers


def test_a_locked_gate_forces_a_reanchor_in_both():
    params = rd.load_scenario("fig2d").params
    tw = agree(lambda ulps: twin("ekf", params, ulps=ulps, **RECOMMENDED_OPTIONS),
               lambda tw: _orbit_feed(tw, [0.0, 0.0], n=600, burst=(300, 330)), 600)
    assert tw.py.reanchors == round(tw.c.state[EREANCH]) >= 1


def _recommended_with_max_readings(params, max_readings):
    return InformationEstimator(params, fallback=by_name("ekf", params, **RECOMMENDED_OPTIONS),
                                max_readings=max_readings, **RECOMMENDED_INFO_OPTIONS)


@pytest.mark.parametrize("scenario", ["fig2d", "journal_3d_ideal"])
def test_stored_readings_beyond_max_readings_drop_the_oldest_half_as_in_python(scenario):
    sc = rd.load_scenario(scenario)
    tw = agree(lambda ulps: Twin(_recommended_with_max_readings(sc.params, 300),
                                 CompiledEstimator(_recommended_with_max_readings(sc.params, 300)),
                                 _recommended_with_max_readings(sc.params, 300) if ulps else None),
               lambda tw: rd.simulate(sc, estimator=tw), 1000)
    assert tw.py.fit.readings.n < 300  # the oldest half was dropped at least once


def test_a_capacity_smaller_than_the_run_drops_the_oldest_half_instead_of_overflowing():
    sc = rd.load_scenario("fig2d_realistic")
    small = CompiledEstimator(by_name("recommended", sc.params), capacity=200)
    tr = rd.simulate(sc, estimator=small)
    assert np.all(np.isfinite(tr.estimate))
    assert 100 <= small.state[N] <= 200


@pytest.mark.parametrize("anchor", [1, 5])
@pytest.mark.parametrize("name", ["ekf", "recommended"])
def test_compiled_core_equals_the_python_estimator_on_a_real_recording(anchor, name):
    log = read_log(LIAS)
    inputs = prepare_replay(log, anchor=anchor)
    params = replay_params(inputs)
    results = []
    agree(lambda ulps: twin(name, params, capacity=int(inputs.t.shape[0]), ulps=ulps),
          lambda tw: results.append(replay(log, estimator=tw, params=params, anchor=anchor)), 500)
    assert np.all(np.isfinite(results[-1].estimate))


def _orbit_feed(est, q0, n=400, m=2, range_std=0.05, seed=0, burst=None):
    """Drive an estimator along a wobbling orbit (no navigator), starting from q0."""
    k = np.arange(n + 1)
    radius = 10 + 2 * np.sin(2 * np.pi * k / 170)
    q = np.column_stack([radius * np.cos(2 * np.pi * k / 600), radius * np.sin(2 * np.pi * k / 600)])
    if m == 3:
        q = np.column_stack([q, 3 * np.sin(2 * np.pi * k / 230)])
    r = np.linalg.norm(q, axis=1) + 0.2 + range_std * np.random.default_rng(seed).standard_normal(n + 1)
    r[::37] += 30.0  # gross outliers
    if burst is not None:
        r[burst[0] : burst[1]] += 50.0  # a burst of them: the gate locks, then forces a pass
    est.reset(np.asarray(q0, dtype=float))
    est.initialize(r[0])
    last, acc, steps = r[0], np.zeros(m), 0
    for i in range(1, n + 1):
        acc = acc + (q[i] - q[i - 1])
        steps += 1
        if est.update(r[i], last, acc, steps).accepted:
            last, acc, steps = r[i], np.zeros(m), 0


@settings(max_examples=25, deadline=None)
@given(
    q0=st.lists(st.floats(-30, 30), min_size=3, max_size=3),
    m=st.sampled_from([2, 3]),
    gain=st.floats(0.05, 1.0),
    bias=st.booleans(),
    drift=st.booleans(),
    gate=st.booleans(),
    switch=st.sampled_from([0.0, 0.3, 1.0]),
    seed=st.integers(0, 2**16),
)
def test_random_starts_gains_and_options_agree(q0, m, gain, bias, drift, gate, switch, seed):
    sc = rd.load_scenario("fig2d" if m == 2 else "journal_3d_ideal")
    params = dataclasses.replace(sc.params, estimator_gain=gain * float(sc.params.estimator_gain))
    for name, opts in (("paper", {}), ("ekf", {"estimate_bias": bias, "drift": drift, "switch_ratio": switch,
                                              "gate": gate, "max_drift_speed": 0.3 if drift else None})):
        agree(lambda ulps, name=name, opts=opts: twin(name, params, ulps=ulps, **opts),
              lambda tw: _orbit_feed(tw, q0[:m], m=m, seed=seed), 300)


@settings(max_examples=5, deadline=None)
@given(q0=st.lists(st.floats(-30, 30), min_size=2, max_size=2), seed=st.integers(0, 2**16))
def test_random_starts_agree_for_recommended(q0, seed):
    params = rd.load_scenario("fig2d").params
    agree(lambda ulps: twin("recommended", params, ulps=ulps), lambda tw: _orbit_feed(tw, q0, n=600, seed=seed), 600)


def test_layout_codes_and_sizes():
    params = rd.load_scenario("fig2d").params
    assert layout(PaperEstimator(params), 2, 10)[0] == CODES["paper"] == 0
    assert layout(by_name("ekf", params), 2, 10)[0] == CODES["ekf"] == 1
    code, settings_, size = layout(by_name("recommended", params), 2, 1501)
    assert code == CODES["recommended"] == 2
    assert size >= 1501 * 4  # the readings: x (2), r, t
    assert settings_.dtype == np.float64 and settings_.ndim == 1


@pytest.mark.parametrize(
    ("build", "m", "capacity", "message"),
    [
        (lambda p: by_name("rls", p), 2, 10, "'rls'.*has no compiled core; compiled: paper, ekf, recommended"),
        (lambda p: by_name("gradient", p), 2, 10, "has no compiled core"),
        (lambda p: by_name("ekf", p), 3, 10, "2-dimensional, m = 3"),
        (lambda p: by_name("ekf", p), 4, 10, "m must be 2 or 3"),
        (lambda p: by_name("ekf", p), 2, 0, "capacity must be an integer >= 1"),
        (lambda p: InformationEstimator(p, fallback=by_name("rls", p)), 2, 10, "needs a KalmanEstimator fallback"),
    ],
)
def test_layout_refuses_what_has_no_compiled_core(build, m, capacity, message):
    params = rd.load_scenario("fig2d").params
    with pytest.raises(ParameterError, match=message):
        layout(build(params), m, capacity)


@pytest.mark.parametrize("name", ["ekf", "recommended"])
def test_a_compiled_estimator_flies_the_same_closed_loop(name):
    """CompiledEstimator in the navigator's seat: the trajectory is the Python estimator's."""
    sc = rd.load_scenario("fig2d_realistic").replace(duration=60.0)
    py = rd.simulate(sc, estimator=by_name(name, sc.params))
    comp = CompiledEstimator(by_name(name, sc.params))
    assert comp.name == name and comp.options()["compiled"] is True
    c = rd.simulate(sc, estimator=comp)
    scale = max(1.0, float(np.max(np.abs(py.relative_position))))
    assert np.max(np.abs(py.relative_position - c.relative_position)) <= 1e-9 * scale
    assert np.max(np.abs(py.estimate - c.estimate)) <= 1e-9 * scale
    assert np.array_equal(py.accepted, c.accepted)


class _Calls(CompiledEstimator):
    """A CompiledEstimator that records each call (est_replay's arrays) and the estimate after it."""

    def __init__(self, estimator: Estimator) -> None:
        self.calls: list[tuple] = []
        self.after: list[np.ndarray] = []
        super().__init__(estimator)  # its reset is recorded: the replay's first call

    def _record(self, *call) -> None:
        self.calls.append(call)
        self.after.append(self.estimate)

    def reset(self, initial_estimate):
        super().reset(initial_estimate)
        self._record(RESET, 0.0, 0.0, np.array(initial_estimate, dtype=float), 0)

    def initialize(self, distance):
        super().initialize(distance)
        self._record(INITIALIZE, float(distance), 0.0, np.zeros(self.m), 0)

    def update(self, distance, previous_distance, displacement, steps):
        out = super().update(distance, previous_distance, displacement, steps)
        self._record(UPDATE, float(distance), float(previous_distance), np.array(displacement, dtype=float),
                     int(steps))
        return out


@pytest.mark.parametrize(("scenario", "name"), [("fig2d_realistic", "recommended"), ("journal_3d_noisy", "ekf"),
                                                ("fig3", "paper")])
def test_a_replay_of_the_recorded_calls_gives_the_estimates_of_the_calls_one_by_one(scenario, name):
    """est_replay, the whole sequence in one compiled loop, equals the est_* calls made one at a time
    from Python, to the bit, after every call; two runs in a row, so a reset comes half-way."""
    sc = rd.load_scenario(scenario).replace(duration=30.0)
    rec = _Calls(by_name(name, sc.params))
    rd.simulate(sc, estimator=rec)
    rd.simulate(sc.replace(uav_start=sc.uav_start + 3.0), estimator=rec)
    kinds = [c[0] for c in rec.calls]
    assert kinds.count(INITIALIZE) >= 2 and kinds.count(UPDATE) > 400
    assert RESET in kinds[kinds.index(UPDATE):]  # the second run's reset, after updates
    kind, d, pd, vec, steps = (np.array([c[j] for c in rec.calls]) for j in range(5))
    code, settings, size = layout(by_name(name, sc.params), rec.m, len(rec.calls) + 1)
    out = np.full((len(rec.calls), rec.m), np.nan)
    est_replay(code, settings, np.zeros(size), rec.m, kind.astype(np.int64), d, pd, vec, steps.astype(np.int64), out)
    np.testing.assert_array_equal(out, np.array(rec.after))


def test_a_replay_refuses_arrays_too_short_or_narrow_and_unknown_kinds_before_any_call():
    params = rd.load_scenario("fig2d").params
    code, settings, size = layout(by_name("ekf", params), 2, 10)
    kind = np.array([RESET, INITIALIZE, UPDATE], dtype=np.int64)
    d, vec, steps, out = np.full(3, 10.0), np.zeros((3, 2)), np.ones(3, dtype=np.int64), np.zeros((3, 2))
    state = np.zeros(size)
    with pytest.raises(ValueError, match="a row per call"):
        est_replay(code, settings, state, 2, kind, d, d, vec, steps, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="m columns"):
        est_replay(code, settings, state, 2, kind, d, d, np.zeros((3, 1)), steps, out)
    with pytest.raises(ValueError, match="none of RESET, INITIALIZE, UPDATE"):
        est_replay(code, settings, state, 2, np.array([RESET, 7, UPDATE], dtype=np.int64), d, d, vec, steps, out)
    assert not state.any() and not out.any()  # refused before the first call
    est_replay(code, settings, state, 2, kind, d, d, vec, steps, out)
    assert state.any() and np.all(np.isfinite(out))  # and the same arrays replay


def test_an_edit_of_any_module_of_the_cores_drops_all_their_cached_dispatchers(tmp_path, monkeypatch):
    """numba keys a cache on one file while a caller's cached code holds its callees': the package
    hashes all its sources (and the constants) and flushes every cached dispatcher when they changed."""
    from types import SimpleNamespace

    from rangedock.estimators.compiled import _cache

    real = {p.name for p in _cache._sources()}
    assert {"constants.py", "growing_fit.py", "velocity_windows.py", "stats.py", "slots.py"} <= real
    assert {d.__name__ for d in _cache._dispatchers()} >= {"est_update", "_solve", "_cv_solve", "_gn"}

    sources = [tmp_path / "a.py", tmp_path / "b.py"]
    for p in sources:
        p.write_text("x = 1\n")
    flushed: list[str] = []
    fakes = [SimpleNamespace(_cache=SimpleNamespace(_cache_path=str(tmp_path), flush=lambda n=n: flushed.append(n)))
             for n in ("f", "g")]
    monkeypatch.setattr(_cache, "_sources", lambda: sources)
    monkeypatch.setattr(_cache, "_dispatchers", lambda: fakes)
    _cache.refresh()
    assert flushed == ["f", "g"] and (tmp_path / _cache._MARKER).is_file()  # no stamp yet: flush
    _cache.refresh()
    assert flushed == ["f", "g"]  # the same sources: the caches stay
    sources[1].write_text("x = 2\n")
    _cache.refresh()
    assert flushed == ["f", "g", "f", "g"]  # one module changed: all of them go
    monkeypatch.setattr(_cache, "_sources", lambda: [tmp_path / "missing.py"])
    _cache.refresh()  # a sourceless install: nothing to hash, no error, nothing flushed
    assert len(flushed) == 4
