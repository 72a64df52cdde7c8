"""A flight campaign's pace and outcome: ``section6_wind`` on two workers, a process pool and a Dask LocalCluster.

    PYTHONPATH=src python benchmarks/campaign.py [--flights 100] [--workers 2] [--executors processes,local]
        [--out benchmarks/results/campaign.json] [--update-doc]
    PYTHONPATH=src python benchmarks/campaign.py --from-json --update-doc   # docs/campaign.md from the JSON

For each executor: :func:`rangedock.analysis.campaign.run_campaign` of the shipped ``section6_wind``
(GPS-less ArduCopter SITL, wind 0-6 m/s with turbulence, the real-data UWB chain, the landmark
20-40 m on any bearing) from an empty folder, seed 0: the wall time, flights per wall minute, the
docking rate with its Wilson interval overall and per 2 m/s wind bin, and the docking-time ratio's
quantiles. Both executors fly the same flights (the conditions depend on the seed and the flight's
index only), so their rows differ only by what the SITL does differently from run to run. The
machine's load average is recorded before and after each: on a shared machine, other work slows it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "campaign.json"
DOC = ROOT / "docs" / "campaign.md"
START, END = "<!-- campaign-benchmark:start -->", "<!-- campaign-benchmark:end -->"


def one(executor: str, flights: int, workers: int) -> dict[str, Any]:
    from rangedock.analysis.campaign import load_campaign, run_campaign

    campaign = load_campaign("section6_wind")
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="rangedock-campaign-bench-") as tmp:
        t0 = time.perf_counter()

        def tick(done: int, docked: int) -> None:
            print(f"\r{executor}: {done}/{flights} flights, {docked} docked, {time.perf_counter() - t0:.0f} s",
                  end="", file=sys.stderr, flush=True)

        run = run_campaign(campaign, flights, 0, Path(tmp) / "c", executor=executor, workers=workers, progress=tick)
        wall = time.perf_counter() - t0
        print(file=sys.stderr)
    s = run.summary
    return {"executor": executor, "workers": workers, "flights": s["flights"], "wall_time_s": wall,
            "flights_per_wall_minute": 60.0 * s["flights"] / wall, "docked": s["docked"], "rate": s["rate"],
            "wilson_95": s["wilson_95"], "stop_reasons": s["stop_reasons"], "time_ratio": s["time_ratio"],
            "final_planar_distance_m": s["final_planar_distance_m"], "by_wind": s["by"].get("wind_speed", []),
            "failures": s["failures"], "load_before": list(load_before), "load_after": list(os.getloadavg()),
            "rows": run.rows}


def doc_block(data: dict[str, Any]) -> str:
    from docblock import fmt

    lines = [f"`python benchmarks/campaign.py` ({data['flights']} flights of `section6_wind`, seed 0, "
             f"{data['workers']} workers, {data['cores']} cores):", "",
             "| executor | flights per wall minute | docked | 95 % Wilson | ratio median | ratio p95 | ratio max "
             "| load before |", "|---|---|---|---|---|---|---|---|"]
    for r in data["runs"]:
        lo, hi = r["wilson_95"]
        q = r["time_ratio"]
        lines.append(f"| {r['executor']} | {fmt(r['flights_per_wall_minute'], 1)} | {r['docked']}/{r['flights']} | "
                     f"{fmt(100 * lo, 0)}-{fmt(100 * hi, 0)} % | {fmt(q['p50'])} | {fmt(q['p95'])} | {fmt(q['max'])} "
                     f"| {fmt(r['load_before'][0], 1)} |")
    lines += ["", "By wind speed (the process pool's run):", "", "| wind | docked | median ratio |", "|---|---|---|"]
    for b in data["runs"][0]["by_wind"]:
        lines.append(f"| {b['bin']} | {b['docked']}/{b['flights']} | {fmt(b['median_ratio'])} |")
    fails = [f for r in data["runs"] for f in r["failures"]]
    lines += ["", f"Failures: {len(fails)}" + (": " + "; ".join(f"{r['executor']} flight {f['flight']} "
                                                                   f"{f['stop_reason']} ({f['error']})"
                                                                   for r in data["runs"] for f in r["failures"])
                                                  if fails else ".")]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executors", default="processes,local")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--update-doc", action="store_true")
    ap.add_argument("--from-json", action="store_true")
    args = ap.parse_args(argv)
    if args.from_json:
        data = json.loads(args.out.read_text())
    else:
        runs = [one(e, args.flights, args.workers) for e in args.executors.split(",")]
        data = {"benchmark": "campaign", "campaign": "section6_wind", "flights": args.flights, "workers": args.workers,
                "cores": os.cpu_count(), "runs": runs}
        args.out.write_text(json.dumps(data, indent=1) + "\n")
    print(json.dumps({k: v for k, v in data.items() if k != "runs"} | {"runs": [
        {k: v for k, v in r.items() if k not in ("rows", "by_wind")} for r in data["runs"]]}, indent=1))
    if args.update_doc:
        from docblock import replace_block

        replace_block(DOC, START, END, doc_block(data))
    return data


if __name__ == "__main__":
    main()
