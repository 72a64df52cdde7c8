"""The batch problem: what the kernels are given."""

from __future__ import annotations

import pickle

import numpy as np

import rangedock as rd
from rangedock.sim.batch.problem import make_problem


def test_the_excitation_samples_are_read_only_wherever_the_scenario_was_made() -> None:
    # numba compiles a kernel apart for a read-only and a writable array: the scenario's samples are
    # read-only where it was made and writable where it was unpickled (a process or Dask worker), so
    # each worker compiled the kernels again (the per-world kernel some 45 s cold) unless the problem
    # gives them one flavour
    sc = rd.load_scenario("fig2d")
    moved = pickle.loads(pickle.dumps(sc))
    q0 = np.array([[20.0, 5.0], [-3.0, 8.0]])
    here, there = make_problem(sc, q0, stop_when_docked=False), make_problem(moved, q0, stop_when_docked=False)
    for prob in (here, there):
        assert prob.samples.flags.writeable is False and prob.samples.flags.c_contiguous
    np.testing.assert_array_equal(here.samples, there.samples)
    np.testing.assert_array_equal(here.samples, sc.params.excitation.samples)
