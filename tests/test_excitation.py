import math

import numpy as np
import pytest

from rangedock import ParameterError, excitation


def test_planar_is_remark_iii2():
    ex = excitation.planar(36)
    assert ex.dimension == 2 and ex.half_period == 18 and ex.period == 36
    np.testing.assert_allclose(ex.signal(0), [1.0, 0.0])
    w = 2 * math.pi / 36
    rot = np.array([[math.cos(w), -math.sin(w)], [math.sin(w), math.cos(w)]])
    for k in range(80):  # rho_{k+1} = Pi rho_k, Sigma = I
        np.testing.assert_allclose(ex.signal(k + 1), rot @ ex.signal(k), atol=1e-12)
        np.testing.assert_allclose(ex.signal(k + 18), -ex.signal(k), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ex.samples, axis=1), 1.0)


def test_planar_phase_sets_rho0():
    ex = excitation.planar(8, phase=math.pi / 2)
    np.testing.assert_allclose(ex.signal(0), [0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize(
    ("n", "pattern"),
    [
        (35, r"odd number of steps.*n_steps such as 36"),
        (2, r"n_steps must be an even integer >= 4"),
        (-3, r"n_steps must be an even integer >= 4"),
    ],
)
def test_planar_rejects_bad_n(n, pattern):
    with pytest.raises(ParameterError, match=r"Assumption III\.2 \(2\)"):
        excitation.planar(n)
    with pytest.raises(ParameterError, match=pattern):
        excitation.planar(n)


def test_planar_n_must_be_an_integer():
    with pytest.raises(ParameterError, match="n_steps must be an integer"):
        excitation.planar(36.0)  # type: ignore[arg-type]


def test_spatial_properties_from_the_journal():
    ex = excitation.spatial()
    assert ex.dimension == 3 and ex.half_period == 48
    s = ex.samples
    assert np.max(np.linalg.norm(s, axis=1)) <= 1.0 + 1e-12
    assert np.max(np.linalg.norm(s, axis=1)) == pytest.approx(1.0)
    np.testing.assert_allclose(s[48:], -s[:48], atol=1e-12)
    np.testing.assert_allclose(np.linalg.eigvalsh(ex.excitation_matrix()), [1 / 8, 1 / 8, 3 / 8], atol=1e-12)
    # the cubic form of the journal equals the trigonometric one
    theta = 2 * np.pi * np.arange(96) / 96
    r1, r2 = np.cos(theta), np.sin(theta)
    cubic = np.column_stack([0.5 * (4 * r1**3 - 3 * r1), 0.5 * (3 * r2 - 4 * r2**3), math.sqrt(3) / 2 * r1])
    np.testing.assert_allclose(s, cubic, atol=1e-12)


def test_spatial_failures_name_the_part():
    with pytest.raises(ParameterError, match=r"Assumption III\.2 \(1\).*\|\|sigma_k\|\| must be <= 1"):
        excitation.spatial(r1=0.9, r2=0.9)
    with pytest.raises(ParameterError, match=r"Assumption III\.2 \(2\).*span"):
        excitation.spatial(6)  # sin 3t = 0 at every sample
    with pytest.raises(ParameterError, match=r"odd"):
        excitation.spatial(95)


def test_general_matches_planar_and_finds_k():
    w = 2 * math.pi / 12
    rot = np.array([[math.cos(w), -math.sin(w)], [math.sin(w), math.cos(w)]])
    ex = excitation.general(rot, None, [1.0, 0.0])
    assert ex.half_period == 6 and ex.kind == "general"
    np.testing.assert_allclose(ex.samples, excitation.planar(12).samples, atol=1e-12)


def test_general_with_callables_and_failures():
    # a 3-step sign flip: rho -> -rho every step gives K = 1 but spans only one direction in 2D
    with pytest.raises(ParameterError, match=r"span"):
        excitation.general(lambda r: -r, None, [0.6, 0.8])
    # a rotation by an irrational angle never repeats
    with pytest.raises(ParameterError, match=r"no K <= 50"):
        excitation.general(
            np.array([[math.cos(1.0), -math.sin(1.0)], [math.sin(1.0), math.cos(1.0)]]), None, [1.0, 0.0],
            max_half_period=50,
        )
    with pytest.raises(ParameterError, match=r"unbounded"):
        excitation.general(lambda r: 10 * r, None, [1.0, 0.0], max_half_period=50)
    with pytest.raises(ParameterError, match=r"\(1\)"):
        excitation.general(np.array([[0.0, -1.0], [1.0, 0.0]]), 2 * np.eye(2), [1.0, 0.0])


def test_samples_table_round_trip():
    ex = excitation.planar(8)
    again = excitation.from_dict(ex.to_dict())
    np.testing.assert_array_equal(again.samples, ex.samples)
    gen = excitation.general(np.array([[0.0, -1.0], [1.0, 0.0]]), None, [1.0, 0.0])
    np.testing.assert_array_equal(excitation.from_dict(gen.to_dict()).samples, gen.samples)
    with pytest.raises(ParameterError, match="unknown excitation kind 'circle'"):
        excitation.from_dict({"kind": "circle"})
    with pytest.raises(ParameterError, match="excitation kind 'planar'"):
        excitation.from_dict({"kind": "planar", "steps": 8})
    with pytest.raises(ParameterError, match=r"needs the key\(s\) \['half_period', 'samples'\]"):
        excitation.from_dict({"kind": "samples"})
    with pytest.raises(ParameterError, match="excitation must be a table"):
        excitation.from_dict("planar")  # type: ignore[arg-type]


def test_samples_are_read_only():
    ex = excitation.planar()
    with pytest.raises(ValueError):
        ex.samples[0, 0] = 3.0
