"""Real-data benchmark: the estimators and the offline batch fit on every recording in ../shared/data/uwb.

Two parts, both printed as JSON:

* ``settings``: every estimator on RCV sequences 1, 3 and 6 (each of the 4 anchors the landmark
  in turn: 12 cases), at each odometry-noise level: per case the median landmark error over the
  second half, the final error and whether the run diverged; per estimator the median over the
  12 cases; the ratio of ``recommended``'s median to the batch fit's.
* ``lodo``: the leave-one-dataset-out table over *every* recording (RCV 1-6, LIAS, libRSF; every
  anchor of each). The datasets are RCV 1/3/6 (where the previous ``recommended`` was tuned),
  RCV 2, RCV 4, LIAS and libRSF; RCV 5 (mostly straight lines, little excitation: even the batch
  fit fails there) is reported apart and never used for tuning. For each held-out dataset the
  configuration of ``recommended`` is chosen among ``CANDIDATES`` by its score on the *other*
  datasets only (the median over their cases of the error ratio to the batch fit), then
  reported on the held-out one beside the batch fit and the previous ``recommended``
  (``window``, the sliding-window fit, kept as the baseline).

Reads ../shared/data/uwb in place (never copied); prints ``{"skipped": reason}`` and exits 0
when it is absent.

    PYTHONPATH=src python benchmarks/realdata.py                       # JSON on stdout
    PYTHONPATH=src python benchmarks/realdata.py --update-doc docs/realdata.md
    PYTHONPATH=src python benchmarks/realdata.py --part lodo           # only the full table
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from shared_data import ENV_VAR, rcv_log_path, uwb_data_dir

from rangedock import estimators as _estimators
from rangedock._jsonutil import jsonable
from rangedock.cli.progress import Progress
from rangedock.io.logs import read_log
from rangedock.replay import BATCH_FIT_NAME, prepare_replay, replay, replay_params

SEQUENCES = (1, 3, 6)
ANCHORS = (1, 2, 3, 4)
START, END = "<!-- realdata-table:start -->", "<!-- realdata-table:end -->"
LODO_START, LODO_END = "<!-- realdata-lodo:start -->", "<!-- realdata-lodo:end -->"

#: The recordings of the leave-one-dataset-out table: dataset -> [(file under data/uwb, label)].
#: Every anchor of each recording is the landmark in turn.
RECORDINGS: dict[str, list[tuple[str, str]]] = {
    "rcv-1/3/6": [(f"rcv/rcv_{k}_ranges.csv", f"rcv {k}") for k in (1, 3, 6)],
    "rcv-2": [("rcv/rcv_2_ranges.csv", "rcv 2")],
    "rcv-4": [("rcv/rcv_4_ranges.csv", "rcv 4")],
    "lias": [("lias/lias_fast_tag0_ranges.csv", "lias fast tag 0")],
    "librsf": [("librsf/librsf_ranges.csv", "librsf labyrinth")],
    "rcv-5": [("rcv/rcv_5_ranges.csv", "rcv 5")],
}

#: Reported apart, never used to tune: the low-excitation case (mostly straight lines).
LOW_EXCITATION = ("rcv-5",)

#: The previous ``recommended`` (sliding window of 1500 readings, ratios tuned on RCV 1/3/6).
BASELINE_NAME = "window"

#: Configurations of ``recommended`` the leave-one-dataset-out protocol chooses among (by the
#: score on the other datasets): its defaults, and the two settings that are not fixed by the
#: sensor alone (the assumed range noise and the horizon of the predictive comparison) moved
#: by a factor 2 either way.
CANDIDATES: dict[str, dict[str, Any]] = {
    "default": {},
    "range_std x2": {"range_std": 0.2},
    "compare 2x longer": {"compare_time": 20.0},
}


def _factories(candidates: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {BASELINE_NAME: lambda params: _estimators.windowed(params)}
    for label, opts in candidates.items():
        out[f"recommended[{label}]"] = (lambda o: lambda params: _estimators.recommended(params, **o))(opts)
    return out


def run_lodo(candidates: dict[str, dict[str, Any]], noise: float, seed: int, bar: Progress | None) -> dict[str, Any]:
    """Every anchor of every recording through the baseline, each candidate and the batch fit."""
    base = uwb_data_dir()
    assert base is not None
    factories = _factories(candidates)
    cases: list[dict[str, Any]] = []
    for dataset, recs in RECORDINGS.items():
        for rel, label in recs:
            path = base / rel
            if not path.is_file():
                continue
            log = read_log(path)
            for anchor in log.anchors:
                res: dict[str, Any] = {}
                n = 0
                for name, make in [*factories.items(), (BATCH_FIT_NAME, None)]:
                    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(label.encode()), int(anchor)]))
                    inputs = prepare_replay(log, anchor=anchor, odometry_noise=noise, seed=rng)
                    n = int(inputs.t.shape[0])
                    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(label.encode()), int(anchor)]))
                    t0 = time.process_time()
                    if make is None:
                        r = replay(log, estimator=BATCH_FIT_NAME, anchor=anchor, odometry_noise=noise, seed=rng)
                    else:
                        params = replay_params(inputs)
                        est = make(params)
                        r = replay(log, estimator=est, params=params, anchor=anchor, odometry_noise=noise, seed=rng)
                    cpu = time.process_time() - t0
                    s = r.summary()
                    res[name] = {
                        "median_error_second_half_m": jsonable(s.median_error_second_half_m),
                        "final_error_m": jsonable(s.final_error_m),
                        "diverged": s.diverged,
                        "cpu_ms_per_range": round(1e3 * cpu / max(n, 1), 4),
                    }
                    if make is not None and hasattr(est, "quality"):
                        # the quality figure published with the final estimate
                        res[name]["final_quality"] = jsonable(est.quality)
                    if bar is not None:
                        bar.update()
                cases.append({"dataset": dataset, "recording": label, "anchor": int(anchor), "n_ranges": n,
                              "results": res})
    return {"odometry_noise_m": noise, "seed": seed, "cases": cases,
            "table": lodo_table(cases, list(factories), list(candidates))}


def _err(case: dict[str, Any], name: str) -> float:
    v = case["results"][name]["median_error_second_half_m"]
    return math.inf if v is None else float(v)


def _stats(cases: list[dict[str, Any]], name: str) -> dict[str, Any]:
    e = np.array([_err(c, name) for c in cases])
    fin = np.array([math.inf if c["results"][name]["final_error_m"] is None else c["results"][name]["final_error_m"]
                    for c in cases])
    return {
        "median_m": jsonable(float(np.median(e))),
        "worst_m": jsonable(float(np.max(e))),
        "above_1m": int(np.count_nonzero(e > 1.0)),
        "diverged": int(sum(bool(c["results"][name]["diverged"]) for c in cases)),
        "median_final_m": jsonable(float(np.median(fin))),
    }


def _score(cases: list[dict[str, Any]], name: str) -> float:
    """The tuning score: the median over the cases of error / batch-fit error (lower is better)."""
    ratios = [_err(c, name) / max(_err(c, BATCH_FIT_NAME), 0.01) for c in cases]
    return float(np.median(ratios)) if ratios else math.inf


def lodo_table(cases: list[dict[str, Any]], names: list[str], candidates: list[str]) -> list[dict[str, Any]]:
    datasets = list(dict.fromkeys(c["dataset"] for c in cases))
    rows = []
    for held in datasets:
        mine = [c for c in cases if c["dataset"] == held]
        others = [c for c in cases if c["dataset"] != held and c["dataset"] not in LOW_EXCITATION]
        scores = {label: _score(others, f"recommended[{label}]") for label in candidates}
        chosen = min(candidates, key=lambda label: (scores[label], candidates.index(label)))
        rec = _stats(mine, f"recommended[{chosen}]")
        fit = _stats(mine, BATCH_FIT_NAME)
        old = _stats(mine, BASELINE_NAME)
        ratio = None if rec["median_m"] is None or not fit["median_m"] else rec["median_m"] / fit["median_m"]
        old_ratio = None if old["median_m"] is None or not fit["median_m"] else old["median_m"] / fit["median_m"]
        rows.append({
            "held_out": held, "low_excitation": held in LOW_EXCITATION, "cases": len(mine),
            "tuned_on": [d for d in datasets if d != held and d not in LOW_EXCITATION],
            "scores_on_tuning_set": scores, "chosen": chosen,
            "recommended": rec, "batch_fit": fit, BASELINE_NAME: old,
            "ratio_recommended_to_batch_fit": jsonable(ratio), "ratio_window_to_batch_fit": jsonable(old_ratio),
            "cpu_ms_per_range_median": float(np.median([c["results"][f"recommended[{chosen}]"]["cpu_ms_per_range"]
                                                        for c in mine])),
        })
    held_out = [c for c in cases if c["dataset"] not in ("rcv-1/3/6",) and c["dataset"] not in LOW_EXCITATION]
    if held_out:
        first = f"recommended[{candidates[0]}]"
        rows.append({"held_out": "all but rcv-1/3/6 and rcv-5", "cases": len(held_out), "chosen": candidates[0],
                     "recommended": _stats(held_out, first),
                     "batch_fit": _stats(held_out, BATCH_FIT_NAME), BASELINE_NAME: _stats(held_out, BASELINE_NAME)})
    return rows


def lodo_markdown(lodo: dict[str, Any]) -> str:
    def f(v: Any, nd: int = 3) -> str:
        return "-" if v is None else f"{v:.{nd}f}"

    lines = [
        "Generated by `PYTHONPATH=src python benchmarks/realdata.py --update-doc docs/realdata.md` "
        f"(odometry noise {lodo['odometry_noise_m']} m per range interval; median landmark error over the second "
        "half of each case, then over the cases of the dataset [m]; `window` is the previous `recommended`).",
        "",
        "| held-out dataset | cases | chosen on the others | recommended | batch fit | ratio | worst | > 1 m "
        "| diverged | window (previous) | ratio | worst | > 1 m | replay ms / range * |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in lodo["table"]:
        rec, fit, old = r["recommended"], r["batch_fit"], r[BASELINE_NAME]
        name = r["held_out"] + (" (low excitation, reported apart)" if r.get("low_excitation") else "")
        rr = None if not fit["median_m"] or rec["median_m"] is None else rec["median_m"] / fit["median_m"]
        ro = None if not fit["median_m"] or old["median_m"] is None else old["median_m"] / fit["median_m"]
        lines.append(
            f"| {name} | {r['cases']} | {r['chosen']} | {f(rec['median_m'])} | {f(fit['median_m'])} | {f(rr, 2)} "
            f"| {f(rec['worst_m'])} | {rec['above_1m']} | {rec['diverged']} | {f(old['median_m'])} | {f(ro, 2)} "
            f"| {f(old['worst_m'])} | {old['above_1m']} | {f(r.get('cpu_ms_per_range_median'))} |"
        )
    first = f"recommended[{next(iter(lodo.get('candidates') or {'default': {}}))}]"
    lines += ["", "\\* CPU time of the whole replay of `recommended` per range, median over the cases, with the "
              "log's preparation and under whatever load the machine had; the estimator's own cost is "
              "`benchmarks/estimator_cost.py`'s."]
    lines += ["", f"Per case (`{first}`; median error over the second half [m]; **D** = diverged):", "",
              "| dataset | recording | anchor | ranges | recommended | batch fit | window (previous) "
              "| recommended's final model / height / std [m] |",
              "|---|---|---|---|---|---|---|---|"]
    for c in lodo["cases"]:
        cells = []
        for n in (first, BATCH_FIT_NAME, BASELINE_NAME):
            r = c["results"][n]
            cells.append(f(r["median_error_second_half_m"]) + (" **D**" if r["diverged"] else ""))
        q = c["results"][first].get("final_quality") or {}
        quality = (f"{q.get('model', '-')} / {'ambiguous' if q.get('planar_ambiguous') else 'observed'} / "
                   f"{f(q.get('std_m'))} ({q.get('source', '-')})")
        lines.append(f"| {c['dataset']} | {c['recording']} | {c['anchor']} | {c['n_ranges']} | " + " | ".join(cells)
                     + f" | {quality} |")
    lines.append("")
    return "\n".join(lines)




def run_setting(names: list[str], noise: float, seed: int, bar: Progress) -> dict[str, Any]:
    cases = []
    for seq in SEQUENCES:
        path = rcv_log_path(seq)
        assert path is not None
        log = read_log(path)
        for anchor in ANCHORS:
            results: dict[str, Any] = {}
            for name in names:
                # The same odometry noise for every estimator of a case (a fair comparison).
                rng = np.random.default_rng(np.random.SeedSequence([seed, seq, anchor]))
                s = replay(log, estimator=name, anchor=anchor, odometry_noise=noise, seed=rng).summary()
                results[name] = {
                    "median_error_second_half_m": jsonable(s.median_error_second_half_m),
                    "final_error_m": jsonable(s.final_error_m),
                    "diverged": s.diverged,
                    "rejections": s.rejections,
                }
                bar.update()
            cases.append({"sequence": seq, "anchor": anchor, "n_ranges": s.n_ranges, "results": results})
    summary: dict[str, Any] = {}
    for name in names:
        med = [c["results"][name]["median_error_second_half_m"] for c in cases]
        fin = [c["results"][name]["final_error_m"] for c in cases]
        med_f = [np.inf if v is None else v for v in med]
        fin_f = [np.inf if v is None else v for v in fin]
        summary[name] = {
            "median_of_median_errors_m": jsonable(float(np.median(med_f))),
            "median_final_error_m": jsonable(float(np.median(fin_f))),
            "worst_median_error_m": jsonable(float(np.max(med_f))),
            "diverged_cases": int(sum(c["results"][name]["diverged"] for c in cases)),
        }
    ratio = None
    if "recommended" in summary:
        a = summary["recommended"]["median_of_median_errors_m"]
        b = summary[BATCH_FIT_NAME]["median_of_median_errors_m"]
        ratio = None if a is None or b is None or b == 0 else a / b
    return {
        "odometry_noise_m": noise,
        "seed": seed,
        "cases": cases,
        "summary": summary,
        "ratio_recommended_to_batch_fit": ratio,
    }


def markdown(report: dict[str, Any]) -> str:
    names = report["estimators"]
    lines = [
        f"Generated by `PYTHONPATH=src python benchmarks/realdata.py --update-doc docs/realdata.md` "
        f"(estimators available: {', '.join(n for n in names if n != BATCH_FIT_NAME)}; "
        f"not available: {', '.join(report['unavailable']) or 'none'}).",
        "",
    ]

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3f}"

    for setting in report["settings"]:
        noise = setting["odometry_noise_m"]
        lines.append(f"### Odometry noise sigma = {noise} m per range interval (seed {setting['seed']})")
        lines.append("")
        lines.append("Median landmark error over the second half [m] (final error [m]; **D** = diverged):")
        lines.append("")
        lines.append("| sequence | anchor | " + " | ".join(names) + " |")
        lines.append("|---|---|" + "---|" * len(names))
        for c in setting["cases"]:
            cells = []
            for n in names:
                r = c["results"][n]
                cells.append(f"{f(r['median_error_second_half_m'])} ({f(r['final_error_m'])})"
                             + (" **D**" if r["diverged"] else ""))
            lines.append(f"| {c['sequence']} | {c['anchor']} | " + " | ".join(cells) + " |")
        lines.append("")
        lines.append("| over the 12 cases | " + " | ".join(names) + " |")
        lines.append("|---|" + "---|" * len(names))
        s = setting["summary"]
        lines.append("| median of the median errors [m] | " + " | ".join(
            f(s[n]["median_of_median_errors_m"]) for n in names) + " |")
        lines.append("| median final error [m] | " + " | ".join(f(s[n]["median_final_error_m"]) for n in names) + " |")
        lines.append("| diverged cases | " + " | ".join(str(s[n]["diverged_cases"]) for n in names) + " |")
        ratio = setting["ratio_recommended_to_batch_fit"]
        lines.append("")
        lines.append(
            "Ratio recommended / batch fit (median of the median errors): "
            + ("n/a (no `recommended` estimator in this build)" if ratio is None else f"{ratio:.2f}")
        )
        lines.append("")
    return "\n".join(lines)


def update_doc(path: Path, table: str, start: str = START, end: str = END) -> None:
    text = path.read_text()
    if start not in text or end not in text:
        raise SystemExit(f"{path}: no {start} ... {end} block to replace")
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    path.write_text(head + start + "\n" + table + "\n" + end + tail)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--part", choices=("all", "rcv", "lodo"), default="all",
                        help="rcv: every estimator on RCV 1/3/6; lodo: the leave-one-dataset-out table; all: both")
    parser.add_argument("--odometry-noise", type=float, nargs="+", default=[0.0, 0.005], metavar="SIGMA",
                        help="odometry noise levels of the RCV 1/3/6 part [m per range interval] (default 0 and 0.005)")
    parser.add_argument("--lodo-noise", type=float, default=0.0, metavar="SIGMA",
                        help="odometry noise of the leave-one-dataset-out part (default 0)")
    parser.add_argument("--candidates", nargs="+", default=None, choices=list(CANDIDATES),
                        help="configurations of recommended the leave-one-dataset-out part chooses among (default all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--estimators", nargs="+", default=None, help="default: every available one")
    parser.add_argument("--out", type=Path, default=None, metavar="JSON", help="also write the report here")
    parser.add_argument("--update-doc", type=Path, default=None, metavar="MD",
                        help="replace the table blocks of this markdown file (docs/realdata.md)")
    parser.add_argument("--from-json", type=Path, default=None, metavar="JSON",
                        help="write the tables of a report saved with --out (with --update-doc) instead of running")
    args = parser.parse_args(argv)
    if args.from_json is not None:
        saved = json.loads(args.from_json.read_text())
        if args.update_doc is None:
            raise SystemExit("--from-json needs --update-doc MD")
        if "settings" in saved:
            update_doc(args.update_doc, markdown(saved))
        if "lodo" in saved:
            update_doc(args.update_doc, lodo_markdown(saved["lodo"]), LODO_START, LODO_END)
        print(f"tables of {args.from_json} written to {args.update_doc}", file=sys.stderr)
        return 0
    base = uwb_data_dir()
    missing = [s for s in SEQUENCES if rcv_log_path(s) is None]
    if base is None or missing:
        if base is None:
            reason = (
                "shared UWB data not found (looked in ../shared/data/uwb next to the repository root; "
                f"set {ENV_VAR} to the shared folder)"
            )
        else:
            reason = f"RCV sequences {missing} missing in {base}"
        print(json.dumps({"benchmark": "realdata", "skipped": reason}))
        return 0
    avail = _estimators.available()
    names = list(args.estimators) if args.estimators else avail
    wanted = ("paper", "recommended", "rls", "mig", "ekf")
    unavailable = [n for n in wanted if n not in avail]
    if BATCH_FIT_NAME not in names:
        names.append(BATCH_FIT_NAME)
    start = time.perf_counter()
    report: dict[str, Any] = {"benchmark": "realdata", "data": str(base),
                              "divergence": "final landmark error > 10 m or not finite"}
    if args.part in ("all", "rcv"):
        total = len(args.odometry_noise) * len(SEQUENCES) * len(ANCHORS) * len(names)
        with Progress(total, "replays (RCV 1/3/6)") as bar:
            settings = [run_setting(names, float(noise), args.seed, bar) for noise in args.odometry_noise]
        report.update({"sequences": list(SEQUENCES), "anchors": list(ANCHORS), "estimators": names,
                       "unavailable": unavailable, "settings": settings})
    if args.part in ("all", "lodo"):
        chosen = {k: CANDIDATES[k] for k in (args.candidates or list(CANDIDATES))}
        n_cases = 0
        for recs in RECORDINGS.values():
            for rel, _ in recs:
                if (base / rel).is_file():
                    n_cases += len(read_log(base / rel).anchors)
        with Progress(n_cases * (len(chosen) + 2), "replays (every recording)") as bar:
            report["lodo"] = run_lodo(chosen, float(args.lodo_noise), args.seed, bar)
        report["lodo"]["candidates"] = chosen
    report["elapsed_s"] = round(time.perf_counter() - start, 2)
    text = json.dumps(report, indent=1)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    if args.update_doc is not None:
        if "settings" in report:
            update_doc(args.update_doc, markdown(report))
        if "lodo" in report:
            update_doc(args.update_doc, lodo_markdown(report["lodo"]), LODO_START, LODO_END)
        print(f"tables written to {args.update_doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
