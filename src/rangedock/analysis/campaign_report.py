"""A campaign's summary (``DIR/summary.json``) and report (``DIR/report.md``), from its rows.

The docking rate with its 95 % Wilson interval, overall and per condition bin (wind speed,
distance, GPS); the docking-time ratio to the ideal-sensor single integrator and the final
distance as quantiles; every failure by stop reason with the command that replays its flight.
The figures are drawn by :mod:`rangedock.plotting.campaign` (``rangedock campaign`` draws them
before it writes the report, which then shows them).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._jsonutil import jsonable
from .montecarlo import wilson_interval

__all__ = ["summarize", "write_summary", "write_report", "report_text"]

#: Wind-speed bins [m/s]: 2 m/s wide.
WIND_BIN = 2.0


def _rate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    n, k = len(rows), sum(bool(r.get("docked")) for r in rows)
    lo, hi = wilson_interval(k, n) if n else (math.nan, math.nan)
    ratios = [r["time_ratio"] for r in rows if r.get("docked") and r.get("time_ratio") is not None]
    return {"flights": n, "docked": k, "rate": k / n if n else None, "wilson_95": [lo, hi],
            "median_ratio": float(np.median(ratios)) if ratios else None}


def _quantiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p5": None, "p50": None, "p95": None, "max": None}
    a = np.asarray(values, dtype=float)
    return {"p5": float(np.quantile(a, 0.05)), "p50": float(np.median(a)), "p95": float(np.quantile(a, 0.95)),
            "max": float(a.max())}


def _bins(rows: list[dict[str, Any]], key: str, edges: list[float], unit: str) -> list[dict[str, Any]]:
    out = []
    for lo, hi in zip(edges, edges[1:], strict=False):
        last = hi == edges[-1]
        inside = [r for r in rows if r.get(key) is not None and lo <= r[key] and (r[key] < hi or last and r[key] <= hi)]
        if inside:
            out.append({"bin": f"{lo:g}-{hi:g} {unit}", "low": lo, "high": hi, **_rate(inside)})
    return out


def summarize(campaign: Any, seed: int, flights: int, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary of a campaign's rows (``rows``: the flights that ended, by flight)."""
    docked = [r for r in rows if r.get("docked")]
    reasons: dict[str, int] = {}
    for r in rows:
        reasons[str(r.get("stop_reason"))] = reasons.get(str(r.get("stop_reason")), 0) + 1
    by: dict[str, Any] = {"gps": [{"bin": "GPS" if g else "GPS-less", **_rate([r for r in rows if bool(r["gps"]) == g])}
                                  for g in (False, True) if any(bool(r["gps"]) == g for r in rows)]}
    winds = [r["wind_speed_mps"] for r in rows if r.get("wind_speed_mps") is not None]
    if winds:
        top = WIND_BIN * max(1, math.ceil(max(winds) / WIND_BIN))
        by["wind_speed"] = _bins(rows, "wind_speed_mps", list(np.arange(0.0, top + 1e-9, WIND_BIN)), "m/s")
    span = campaign.distance_m
    if span.hi > span.lo:
        by["distance"] = _bins(rows, "distance_m", list(np.linspace(span.lo, span.hi, 5)), "m")
    return {
        "campaign": campaign.name, "stack": campaign.stack, "scenario": campaign.scenario,
        "estimator": campaign.estimator, "seed": int(seed), "flights_planned": int(flights), "flights": len(rows),
        **{k: v for k, v in _rate(rows).items() if k != "flights"},
        "stop_reasons": dict(sorted(reasons.items())),
        "time_ratio": _quantiles([r["time_ratio"] for r in docked if r.get("time_ratio") is not None]),
        "final_planar_distance_m": _quantiles([r["final_planar_distance_m"] for r in docked
                                               if r.get("final_planar_distance_m") is not None]),
        "by": by,
        "failures": [{"flight": r["flight"], "stop_reason": r.get("stop_reason"), "error": r.get("error") or "",
                      "replay": f"rangedock replay flights/{r['flight']}/flight.csv"}
                     for r in rows if not r.get("docked")],
    }


def _atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_summary(out: Path, summary: dict[str, Any]) -> Path:
    path = Path(out) / "summary.json"
    _atomic(path, json.dumps(jsonable(summary), indent=1, allow_nan=False) + "\n")
    return path


def _f(x: Any, digits: int = 2) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _pct(rate: dict[str, Any]) -> str:
    lo, hi = rate["wilson_95"]
    return (f"{rate['docked']}/{rate['flights']} ({_f(100 * rate['rate'], 0)} %, 95 % Wilson "
            f"{_f(100 * lo, 0)}-{_f(100 * hi, 0)} %)" if rate["flights"] else "no flights")


def report_text(campaign: Any, summary: dict[str, Any], figures: list[str] = ()) -> str:  # type: ignore[assignment]
    """``report.md``: the summary as a page, with the figures (file names in the folder)."""
    s = summary
    lines = [f"# Campaign {s['campaign']}", "",
             f"{campaign.description or campaign.stack}", "",
             f"Stack {s['stack']}, scenario `{s['scenario']}`, estimator `{s['estimator']}`, seed {s['seed']}: "
             f"{s['flights']} of {s['flights_planned']} flights ended.", "",
             f"**Docked: {_pct(s)}.** Stop reasons: "
             + ", ".join(f"{k} {v}" for k, v in s["stop_reasons"].items()) + ".", ""]
    q, fd = s["time_ratio"], s["final_planar_distance_m"]
    lines += ["| of the docked flights | p5 | median | p95 | max |", "|---|---|---|---|---|",
              f"| docking time / single integrator's | {_f(q['p5'])} | {_f(q['p50'])} | {_f(q['p95'])} | "
              f"{_f(q['max'])} |",
              f"| final true planar distance [m] | {_f(fd['p5'])} | {_f(fd['p50'])} | {_f(fd['p95'])} | "
              f"{_f(fd['max'])} |", ""]
    for key, title in (("wind_speed", "wind speed"), ("distance", "landmark distance"), ("gps", "GPS")):
        bins = s["by"].get(key)
        if not bins:
            continue
        lines += [f"By {title}:", "", "| bin | docked | median ratio |", "|---|---|---|"]
        lines += [f"| {b['bin']} | {_pct(b)} | {_f(b['median_ratio'])} |" for b in bins]
        lines.append("")
    if s["failures"]:
        lines += ["Failures (replay a flight from this folder with its command):", "",
                  "| flight | stop reason | what | replay |", "|---|---|---|---|"]
        lines += [f"| {f['flight']} | {f['stop_reason']} | {f['error'] or ''} | `{f['replay']}` |"
                  for f in s["failures"]]
        lines.append("")
    else:
        lines += ["No flight failed.", ""]
    for name in figures:
        lines += [f"![{name}]({name})", ""]
    return "\n".join(lines)


def write_report(out: Path, campaign: Any, summary: dict[str, Any], figures: list[str] = ()) -> list[Path]:  # type: ignore[assignment]
    """Write ``summary.json`` and ``report.md`` into ``out``; their paths."""
    path = Path(out) / "report.md"
    written = [write_summary(out, summary)]
    _atomic(path, report_text(campaign, summary, list(figures)))
    return [*written, path]
