"""Many runs: Monte Carlo (:mod:`.montecarlo`), parameter sweeps (:mod:`.sweep`), and where
they execute (:mod:`.executor`: in this process, a process pool, Dask).

The batch engine they use lives beside the one-world simulator, in :mod:`rangedock.sim.batch`.
"""
