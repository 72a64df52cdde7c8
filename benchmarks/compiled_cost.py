"""Cost per update of the compiled estimator cores, and their compile time (JSON on stdout).

For each input sequence - a simulated ``fig2d_realistic`` run (the Monte Carlo target of issue
10: 1,500 steps per world), ``journal_3d_noisy``, and one anchor of each real recording in
../shared/data/uwb when present (a LIAS slice from tests/data otherwise) - the Python estimator
is driven through the navigator once and every call it gets is recorded; the same calls are
then fed to the compiled core (``rangedock.estimators.compiled``) from a compiled loop (its
``est_replay``, cached with the cores), so no Python runs between two updates, ``--repeats``
times. Reported per sequence and estimator:

* ``ns_per_update``: the CPU time (``time.process_time``, minimum over the repeats) of the
  whole sequence (reset, initialize, every update, the estimate read after each) divided by
  its updates: what one world of a compiled Monte Carlo pays per range;
* ``python_ns_per_update``: the same calls to the Python estimator, for scale;
* ``max_gap``: the largest |q_compiled - q_python| / max(1, |q_python|) over the sequence.

The compile time of the cores (one dispatch compiles all three: paper, ekf, recommended) is
measured in a fresh interpreter with an empty numba cache (``compile_s``), and the load time
from the cache (``cached_load_s``).

    PYTHONPATH=src python benchmarks/compiled_cost.py --out benchmarks/results/compiled_cost.json \
        --update-doc docs/estimators.md
    python benchmarks/compiled_cost.py --from-json benchmarks/results/compiled_cost.json --update-doc docs/estimators.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from docblock import replace_block
from shared_data import uwb_data_dir

import rangedock as rd
from rangedock.cli.progress import Progress
from rangedock.estimators import Estimator, by_name
from rangedock.estimators.compiled import INITIALIZE, RESET, UPDATE, est_replay, layout
from rangedock.io.logs import read_log
from rangedock.replay import prepare_replay, replay, replay_params

START, END = "<!-- compiled-cost:start -->", "<!-- compiled-cost:end -->"
ESTIMATORS = ("paper", "ekf", "recommended")
RECORDINGS = (
    ("rcv/rcv_1_ranges.csv", 1, "rcv 1 anchor 1 (5.5 Hz)"),
    ("lias/lias_fast_tag0_ranges.csv", 1, "lias anchor 1 (100 Hz)"),
    ("librsf/librsf_ranges.csv", 105, "librsf anchor 105 (2 Hz)"),
)
LIAS_SLICE = Path(__file__).resolve().parents[1] / "tests" / "data" / "lias" / "lias_fast_tag0_slice_ranges.csv"


class Recorder(Estimator):
    """Passes every call to ``inner`` and records it (its kind: RESET, INITIALIZE or UPDATE)."""

    def __init__(self, inner: Estimator) -> None:
        self.inner, self.name, self.calls = inner, inner.name, []

    @property
    def estimate(self):
        return self.inner.estimate

    @property
    def bias(self):
        return self.inner.bias

    def reset(self, initial_estimate):
        self.calls.append((RESET, 0.0, 0.0, np.array(initial_estimate, dtype=float), 0))
        self.inner.reset(initial_estimate)

    def initialize(self, distance):
        self.calls.append((INITIALIZE, float(distance), 0.0, None, 0))
        self.inner.initialize(distance)

    def update(self, distance, previous_distance, displacement, steps):
        self.calls.append((UPDATE, float(distance), float(previous_distance), np.array(displacement, dtype=float),
                           int(steps)))
        return self.inner.update(distance, previous_distance, displacement, steps)


def _arrays(calls: list, m: int) -> tuple[np.ndarray, ...]:
    n = len(calls)
    kind = np.array([c[0] for c in calls], dtype=np.int64)
    d = np.array([c[1] for c in calls])
    pd = np.array([c[2] for c in calls])
    vec = np.zeros((n, m))
    for i, c in enumerate(calls):
        if c[3] is not None:
            vec[i] = c[3]
    steps = np.array([c[4] for c in calls], dtype=np.int64)
    return kind, d, pd, vec, steps


def _python_time(calls: list, name: str, params: Any) -> float:
    est = by_name(name, params)
    clock = time.process_time
    t0 = clock()
    for k, d, pd, vec, steps in calls:
        if k == RESET:
            est.reset(vec)
        elif k == INITIALIZE:
            est.initialize(d)
        else:
            est.update(d, pd, vec, steps)
        _ = est.estimate
    return clock() - t0


def _python_estimates(calls: list, name: str, params: Any) -> np.ndarray:
    est = by_name(name, params)
    out = []
    for k, d, pd, vec, steps in calls:
        if k == RESET:
            est.reset(vec)
        elif k == INITIALIZE:
            est.initialize(d)
        else:
            est.update(d, pd, vec, steps)
        out.append(np.array(est.estimate))
    return np.array(out)


def sequences() -> list[tuple[str, Any, Any]]:
    """(label, params, runner(estimator) -> None driving the navigator once)."""
    out: list[tuple[str, Any, Any]] = []
    for scn in ("fig2d_realistic", "journal_3d_noisy"):
        sc = rd.load_scenario(scn)
        out.append((f"{scn} (simulated)", sc.params, lambda est, sc=sc: rd.simulate(sc, estimator=est)))
    base = uwb_data_dir()
    recs = [(base / rel, a, label) for rel, a, label in RECORDINGS] if base is not None else []
    recs = [r for r in recs if r[0].is_file()] or [(LIAS_SLICE, 1, "lias slice anchor 1 (100 Hz, tests/data)")]
    for path, anchor, label in recs:
        log = read_log(path)
        params = replay_params(prepare_replay(log, anchor=anchor))
        out.append((label, params,
                    lambda est, log=log, params=params, anchor=anchor: replay(log, estimator=est, params=params,
                                                                              anchor=anchor)))
    return out


def compile_times() -> dict[str, float]:
    """Seconds to compile the cores in a fresh interpreter (empty cache), then to load them."""
    code = ("import time, numpy as np, rangedock as rd\n"
            "from rangedock.estimators import by_name\n"
            "from rangedock.estimators.compiled import CompiledEstimator\n"
            "p = rd.load_scenario('fig2d').params\n"
            "t0 = time.perf_counter()\n"
            "e = CompiledEstimator(by_name('recommended', p), 64)\n"
            "e.initialize(5.0); e.update(5.1, 5.0, np.array([0.1, 0.0]), 1); e.estimate\n"
            "print(time.perf_counter() - t0)\n")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        first = float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                     text=True).stdout.split()[-1])
        again = float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                     text=True).stdout.split()[-1])
    return {"compile_s": round(first, 1), "cached_load_s": round(again, 2)}


def markdown(report: dict[str, Any]) -> str:
    lines = [f"Generated by `{report['command']}` ({report['cpu_count']} cores, load average "
             f"{report['load_average_before'][0]:.1f} before; CPU time, minimum of {report['repeats']}).", "",
             "| input | updates | estimator | compiled [us / update] | Python [us / update] "
             "| largest relative gap |", "|---|---|---|---|---|---|"]
    for r in report["sequences"]:
        for e in ESTIMATORS:
            s = r["estimators"][e]
            lines.append(f"| {r['input']} | {r['updates']} | {e} | {s['ns_per_update'] / 1e3:.2f} "
                         f"| {s['python_ns_per_update'] / 1e3:.1f} | {s['max_gap']:.1e} |")
    c = report["compile"]
    lines += ["", f"Compile time of the three cores (one dispatch), fresh cache: {c['compile_s']} s; "
              f"loading them from numba's cache: {c['cached_load_s']} s. `recommended` compiled, on "
              f"`fig2d_realistic`: {report['fig2d_realistic_recommended_us']:.2f} us per update, so 1,000 worlds "
              f"of it take about {report['fig2d_realistic_1000_worlds_s']:.1f} s of estimator time on one core."
              + _chaos_sentence(report)]
    return "\n".join(lines)


#: A gap above this is an estimator's chaos (its sensitivity to rounding), not a difference of the cores.
CHAOS_GAP = 1e-6


def _chaos_sentence(report: dict[str, Any]) -> str:
    """" The gaps of X on Y are their chaos (above), not the cores'." for the gaps above CHAOS_GAP."""
    chaotic = [f"`{e}` on `{r['input'].split(' (')[0]}`" for r in report["sequences"] for e in ESTIMATORS
               if r["estimators"][e]["max_gap"] > CHAOS_GAP]
    if not chaotic:
        return ""
    many = len(chaotic) > 1
    return f" The gap{'s' if many else ''} of {' and of '.join(chaotic)} {'are their' if many else 'is its'} " \
           "chaos (above), not the cores'."


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-compile-time", action="store_true", help="skip the fresh-cache compile (~1-2 min)")
    parser.add_argument("--out", type=Path, default=None, metavar="JSON", help="also write the report here")
    parser.add_argument("--update-doc", type=Path, default=None, metavar="MD",
                        help="rewrite the generated block of this page (docs/estimators.md)")
    parser.add_argument("--from-json", type=Path, default=None, metavar="JSON",
                        help="only rewrite the doc block from a saved report")
    args = parser.parse_args(argv)
    if args.from_json is not None:
        if args.update_doc is None:
            parser.error("--from-json needs --update-doc")
        replace_block(args.update_doc, START, END, markdown(json.loads(args.from_json.read_text())))
        return 0
    load_before = os.getloadavg()
    seqs = sequences()
    rows: list[dict[str, Any]] = []
    print("compiled_cost: loading (or compiling, once: ~1-2 min) the compiled cores", file=sys.stderr, flush=True)
    with Progress(len(seqs) * len(ESTIMATORS), "sequences") as bar:
        for label, params, run in seqs:
            m = params.dimension
            row: dict[str, Any] = {"input": label, "estimators": {}}
            for name in ESTIMATORS:
                rec = Recorder(by_name(name, params))
                run(rec)
                calls = rec.calls
                kind, d, pd, vec, steps = _arrays(calls, m)
                updates = int(np.count_nonzero(kind == UPDATE))
                code, settings, size = layout(by_name(name, params), m, len(calls) + 1)
                out = np.zeros((len(calls), m))
                best = math.inf
                for _ in range(args.repeats):
                    state = np.zeros(size)
                    t0 = time.process_time()
                    est_replay(code, settings, state, m, kind, d, pd, vec, steps, out)
                    best = min(best, time.process_time() - t0)
                py_best = min(_python_time(calls, name, params) for _ in range(max(1, args.repeats // 2)))
                ref = _python_estimates(calls, name, params)
                scale = np.maximum(1.0, np.linalg.norm(ref, axis=1))
                gap = float(np.max(np.max(np.abs(out - ref), axis=1) / scale))
                row["updates"] = updates
                row["estimators"][name] = {
                    "ns_per_update": round(1e9 * best / max(updates, 1), 1),
                    "python_ns_per_update": round(1e9 * py_best / max(updates, 1), 1),
                    "max_gap": gap,
                }
                bar.update()
            rows.append(row)
    report: dict[str, Any] = {
        "benchmark": "compiled_cost",
        "command": "python benchmarks/compiled_cost.py",
        "clock": "time.process_time, minimum over repeats",
        "repeats": args.repeats,
        "cpu_count": os.cpu_count(),
        "load_average_before": [round(v, 2) for v in load_before],
        "sequences": rows,
    }
    target = rows[0]["estimators"]["recommended"]["ns_per_update"]
    report["fig2d_realistic_recommended_us"] = round(target / 1e3, 3)
    report["fig2d_realistic_1000_worlds_s"] = round(target * 1e-9 * 1000 * rows[0]["updates"], 2)
    if not args.no_compile_time:
        print("compiled_cost: timing a fresh compile (~1-2 min)", file=sys.stderr, flush=True)
        report["compile"] = compile_times()
    else:
        report["compile"] = {"compile_s": math.nan, "cached_load_s": math.nan}
    report["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    text = json.dumps(report, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    if args.update_doc is not None:
        replace_block(args.update_doc, START, END, markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
