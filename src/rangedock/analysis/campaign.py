"""Flight campaigns: many real-autopilot docking flights under sampled conditions, resumable.

A campaign file (TOML, :func:`load_campaign`; shipped: :func:`list_campaigns`) names the flight
stack, the scenario and what is drawn per flight: the landmark's distance, bearing and height,
the wind (ArduPilot SITL's ``SIM_WIND_*``), GPS or GPS-less, airframe parameters (``SIM_*`` on
ArduPilot, ``SIH_*`` on PX4) and the UWB chain's seed. Flight ``i``'s conditions depend only on
``(seed, i)`` (:func:`conditions`), drawn from :func:`rangedock.analysis.montecarlo.run_generator`.

:func:`run_campaign` flies the flights that ``DIR`` does not hold yet on the executors of
Monte Carlo (:mod:`rangedock.analysis.executor`: in this process, a process pool, a Dask
LocalCluster or a scheduler), each in a process of its own
(:mod:`rangedock.analysis.campaign_flight`) with a fresh SITL inside a private network namespace
(``unshare -n``; where that is not allowed, on instance ports of its own, with a warning). Each
flight's row is appended to ``DIR/flights.csv`` as it ends, so a crash or Ctrl-C loses only the
flights in the air, and running the same campaign again flies only the missing ones. A flight
whose process dies (killed, out of memory, a SITL that never answered) is a row too: failed,
with the reason. ``DIR/summary.json`` and ``DIR/report.md`` (with figures, matplotlib) sum it
up (:mod:`rangedock.analysis.campaign_report`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tomllib
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from importlib import resources
from pathlib import Path
from typing import Any

from .._validate import count, real
from ..errors import OutputError, ParameterError, ParameterWarning, ScenarioError
from .executor import check_executor, map_ordered
from .montecarlo import run_generator

__all__ = ["STACKS", "Campaign", "Conditions", "CampaignRun", "FLIGHT_COLUMNS", "list_campaigns",
           "load_campaign", "campaign_from_dict", "conditions", "run_campaign", "read_rows", "namespace_available"]

#: The flight stacks a campaign flies.
STACKS = ("ardupilot", "px4")

_TOP = {"description", "stack", "scenario", "estimator", "speedup", "takeoff_m", "max_time_s", "gps", "landmark",
        "wind", "airframe", "uwb", "flights"}
_LANDMARK = {"distance_m", "bearing_deg", "height_m"}
_WIND = {"speed_mps", "direction_deg", "turbulence_mps"}
#: Parameter prefixes of the simulators' airframes, per stack.
_AIRFRAME_PREFIX = {"ardupilot": "SIM_", "px4": "SIH_"}

#: The columns of ``DIR/flights.csv``, one row per flight that ended.
FLIGHT_COLUMNS = (
    "flight", "seed", "gps", "landmark_north_m", "landmark_east_m", "landmark_down_m", "distance_m", "bearing_deg",
    "wind_speed_mps", "wind_direction_deg", "wind_turbulence_mps", "uwb_seed", "airframe",
    "docked", "stop_reason", "docking_time_s", "ideal_docking_time_s", "time_ratio", "final_planar_distance_m",
    "path_length_m", "max_command_mps", "rejections", "wall_time_s", "error",
)


@dataclass(frozen=True)
class Span:
    """A value drawn uniformly in ``[lo, hi]`` (``lo == hi``: fixed)."""

    lo: float
    hi: float

    def draw(self, rng: Any) -> float:
        return self.lo if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file (see the module docstring and docs/campaign.md)."""

    name: str
    stack: str
    scenario: str
    estimator: str = "recommended"
    speedup: float = 15.0
    takeoff_m: float = 4.0
    max_time_s: float = 300.0
    gps: float = 0.0
    distance_m: Span = Span(20.0, 40.0)
    bearing_deg: Span = Span(0.0, 360.0)
    height_m: Span = Span(2.5, 2.5)
    wind_speed_mps: Span | None = None
    wind_direction_deg: Span = Span(0.0, 360.0)
    wind_turbulence_mps: Span = Span(0.0, 0.0)
    airframe: dict[str, Span] = field(default_factory=dict)
    #: The UWB chain's stages (``[[uwb]]`` tables, as ``[[sensors.range]]`` of a scenario); empty:
    #: the scenario's own range sensor. Seeded per flight.
    uwb: tuple[dict[str, Any], ...] = ()
    #: The number of flights when the command line does not say.
    flights: int | None = None
    description: str = ""

    def range_sensor(self) -> Any:
        """The UWB chain the flights fly: ``[[uwb]]``, else the scenario's."""
        from ..sim.scenario import load_scenario
        from ..sim.sensors import chain_from_list

        return chain_from_list(list(self.uwb), False) if self.uwb else load_scenario(self.scenario).range_sensor

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Conditions:
    """What flight ``flight`` of seed ``seed`` meets; a function of (seed, flight) only."""

    flight: int
    seed: int
    gps: bool
    landmark_ned: tuple[float, float, float]
    distance_m: float
    bearing_deg: float
    wind_speed_mps: float | None
    wind_direction_deg: float | None
    wind_turbulence_mps: float | None
    uwb_seed: int
    airframe: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def list_campaigns() -> list[str]:
    """The shipped campaigns' names."""
    folder = resources.files("rangedock.analysis").joinpath("campaigns")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_campaign(name_or_path: str | Path) -> Campaign:
    """A shipped campaign by name (``"section6_wind"``) or a user's TOML file by path.

    Raises :class:`~rangedock.errors.ScenarioError` (not a file, not TOML, an unknown key) or
    :class:`~rangedock.errors.ParameterError` (a value that breaks a rule), each one line.
    """
    path = Path(name_or_path)
    if str(name_or_path) in list_campaigns() and not path.exists():
        text = resources.files("rangedock.analysis").joinpath(f"campaigns/{name_or_path}.toml").read_text("utf-8")
        name = str(name_or_path)
    elif path.is_file():
        try:
            text = path.read_bytes().decode("utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"{path}: cannot read the campaign as UTF-8 text: {exc}") from None
        name = path.stem
    else:
        raise ScenarioError(f"no campaign {str(name_or_path)!r}: not a file, and not one of the shipped "
                            f"campaigns {list_campaigns()}")
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{name_or_path}: not valid TOML: {exc}") from None
    return campaign_from_dict(table, name=name)


def _span(value: Any, what: str, *, minimum: float | None = None, maximum: float | None = None) -> Span:
    """A number or a ``[lo, hi]`` pair, inside ``[minimum, maximum]``."""
    pair = value if isinstance(value, list) else [value, value]
    if len(pair) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pair):
        raise ParameterError(f"{what} must be a number or a [low, high] pair of numbers, got {value!r}")
    lo, hi = (real(v, what, minimum=minimum, maximum=maximum) for v in pair)
    if lo > hi:
        raise ParameterError(f"{what}: the low end {lo:g} is above the high end {hi:g}")
    return Span(lo, hi)


def _table(table: dict[str, Any], key: str, known: set[str]) -> dict[str, Any]:
    sub = table.get(key, {})
    if not isinstance(sub, dict):
        raise ScenarioError(f"[{key}] must be a table, got {sub!r}")
    unknown = sorted(set(sub) - known) if known else []
    if unknown:
        raise ScenarioError(f"unknown key(s) {unknown} in [{key}]; expected some of {sorted(known)}")
    return sub


def campaign_from_dict(table: dict[str, Any], *, name: str = "campaign") -> Campaign:
    """A :class:`Campaign` from a parsed TOML table, every key and value checked."""
    if not isinstance(table, dict):
        raise ScenarioError(f"a campaign must be a table of keys, got {type(table).__name__}")
    unknown = sorted(set(table) - _TOP)
    if unknown:
        raise ScenarioError(f"unknown campaign key(s) {unknown}; expected some of {sorted(_TOP)}")
    stack = table.get("stack")
    if stack not in STACKS:
        raise ParameterError(f"stack must be one of {list(STACKS)}, got {stack!r}")
    from ..sim.scenario import list_scenarios, load_scenario

    scenario = table.get("scenario")
    if not isinstance(scenario, str):
        raise ParameterError(f"scenario must name a shipped scenario or a TOML file, got {scenario!r}")
    sc = load_scenario(scenario)  # its own one-line errors
    if scenario not in list_scenarios():
        scenario = str(Path(scenario).resolve())  # the flights run elsewhere: the file by its full path
    if sc.params.dimension != 2:
        raise ParameterError(f"scenario {scenario!r} is {sc.params.dimension}D: campaigns fly the planar Section VI "
                             "docking (a 2D scenario)")
    estimator = table.get("estimator", "recommended")
    from ..estimators import by_name

    by_name(estimator, sc.params)  # an unknown name: the estimators' own message
    lm = _table(table, "landmark", _LANDMARK)
    wind = _table(table, "wind", _WIND)
    airframe = _table(table, "airframe", set())
    prefix = _AIRFRAME_PREFIX[stack]
    bad = sorted(k for k in airframe if not (k.startswith(prefix) and k.replace("_", "").isalnum() and k.isupper()))
    if bad:
        raise ParameterError(f"[airframe] of a {stack} campaign takes {prefix}* parameters, got {bad}")
    if "SIM_WIND_SPD" in airframe or "SIM_WIND_DIR" in airframe:
        raise ParameterError("the wind is drawn from [wind], not [airframe]")
    if wind and stack != "ardupilot":
        raise ParameterError("[wind] needs the ArduPilot SITL (SIM_WIND_*); PX4 SIH has no wind")
    takeoff = real(table.get("takeoff_m", 4.0), "takeoff_m", minimum=1.0, maximum=50.0)
    height = _span(lm.get("height_m", max(takeoff - 1.5, 0.0)), "landmark.height_m", minimum=0.0)
    if height.hi >= takeoff:
        raise ParameterError(f"landmark.height_m reaches {height.hi:g} m, not below the flight height takeoff_m "
                             f"{takeoff:g} m: the planar docking flies above the landmark")
    speedup = real(table.get("speedup", 15.0), "speedup", minimum=1.0, maximum=50.0)
    description = table.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(f"description must be text, got {description!r}")
    uwb = table.get("uwb", [])
    if not isinstance(uwb, list) or not all(isinstance(stage, dict) for stage in uwb):
        raise ScenarioError("uwb must be an array of tables ([[uwb]] with kind = ..., as [[sensors.range]] "
                            "of a scenario)")
    from ..sim.sensors import chain_from_list

    chain_from_list(uwb, False)  # each stage checked by the sensor models' own rules
    flights = table.get("flights")
    return Campaign(
        name=name, stack=stack, scenario=scenario, estimator=str(estimator), speedup=speedup, takeoff_m=takeoff,
        max_time_s=real(table.get("max_time_s", 300.0), "max_time_s", minimum=10.0, maximum=3600.0),
        gps=real(table.get("gps", 0.0), "gps (the probability of a GPS flight)", minimum=0.0, maximum=1.0),
        distance_m=_span(lm.get("distance_m", [20.0, 40.0]), "landmark.distance_m", minimum=0.0),
        bearing_deg=_span(lm.get("bearing_deg", [0.0, 360.0]), "landmark.bearing_deg", minimum=-360.0, maximum=720.0),
        height_m=height,
        wind_speed_mps=_span(wind["speed_mps"], "wind.speed_mps", minimum=0.0, maximum=30.0) if wind else None,
        wind_direction_deg=_span(wind.get("direction_deg", [0.0, 360.0]), "wind.direction_deg",
                                 minimum=-360.0, maximum=720.0),
        wind_turbulence_mps=_span(wind.get("turbulence_mps", 0.0), "wind.turbulence_mps", minimum=0.0, maximum=10.0),
        airframe={k: _span(v, f"airframe.{k}") for k, v in sorted(airframe.items())},
        uwb=tuple(uwb), flights=None if flights is None else count(flights, "flights", minimum=1),
        description=description,
    )


def conditions(campaign: Campaign, seed: int, flight: int) -> Conditions:
    """Flight ``flight``'s conditions: drawn in a fixed order from ``run_generator(seed, flight)``,
    every draw made whether or not its range is a single value, so they depend on (seed, flight)
    and the campaign's ranges only."""
    rng = run_generator(seed, flight)
    d, bearing, h = campaign.distance_m.draw(rng), campaign.bearing_deg.draw(rng), campaign.height_m.draw(rng)
    gps = bool(rng.uniform() < campaign.gps)
    speed = campaign.wind_speed_mps.draw(rng) if campaign.wind_speed_mps is not None else None
    direction, turbulence = campaign.wind_direction_deg.draw(rng), campaign.wind_turbulence_mps.draw(rng)
    uwb_seed = int(rng.integers(0, 2**31 - 1))
    airframe = {k: span.draw(rng) for k, span in campaign.airframe.items()}
    b = math.radians(bearing)
    windy = speed is not None
    return Conditions(
        flight=int(flight), seed=int(seed), gps=gps,
        landmark_ned=(round(d * math.cos(b), 3), round(d * math.sin(b), 3), -round(h, 3)),
        distance_m=d, bearing_deg=bearing % 360.0, wind_speed_mps=speed,
        wind_direction_deg=direction % 360.0 if windy else None, wind_turbulence_mps=turbulence if windy else None,
        uwb_seed=uwb_seed, airframe=airframe,
    )


def namespace_available() -> bool:
    """Whether this process may make a private network namespace (``unshare -n``)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    try:
        run = subprocess.run(["unshare", "-n", "sh", "-c", "ip link set lo up"], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return run.returncode == 0


@dataclass
class CampaignRun:
    """What :func:`run_campaign` did: every row of ``DIR/flights.csv`` (by flight), and which it flew now."""

    campaign: Campaign
    seed: int
    flights: int
    out: Path
    rows: list[dict[str, Any]]
    flown_now: list[int]
    summary: dict[str, Any]


def _flight_timeout(campaign: Campaign) -> float:
    """Wall seconds after which a flight's process is ended: its vehicle time (take-off, docking,
    the hold) at the speed-up, five times over, and two minutes to start and stop."""
    return 5.0 * (campaign.max_time_s + 120.0) / campaign.speedup + 120.0


def fly_one(task: dict[str, Any]) -> dict[str, Any]:
    """Fly one flight in its own process (the executors' unit of work); its row."""
    folder = Path(task["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    for stale in ("result.json", "flight.json", "flight.csv", "task.json", "stderr.txt"):
        (folder / stale).unlink(missing_ok=True)  # a flight flown again starts clean
    (folder / "task.json").write_text(json.dumps(task, indent=1) + "\n", encoding="utf-8")
    cmd = [sys.executable, "-m", "rangedock.analysis.campaign_flight", str(folder / "task.json")]
    if task["namespace"]:
        cmd = ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *cmd]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(folder / "stderr.txt", "wb") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, env=env)
        try:
            code: int | None = proc.wait(timeout=task["timeout_s"])
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            code = None
        except BaseException:  # Ctrl-C or a stopping worker: the flight is ended, not left flying
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            raise
    return _row(task, folder, code)


def _row(task: dict[str, Any], folder: Path, code: int | None) -> dict[str, Any]:
    c = task["conditions"]
    row: dict[str, Any] = {
        "flight": c["flight"], "seed": c["seed"], "gps": c["gps"], "landmark_north_m": c["landmark_ned"][0],
        "landmark_east_m": c["landmark_ned"][1], "landmark_down_m": c["landmark_ned"][2],
        "distance_m": round(c["distance_m"], 3), "bearing_deg": round(c["bearing_deg"], 2),
        "wind_speed_mps": c["wind_speed_mps"], "wind_direction_deg": c["wind_direction_deg"],
        "wind_turbulence_mps": c["wind_turbulence_mps"], "uwb_seed": c["uwb_seed"],
        "airframe": json.dumps(c["airframe"], sort_keys=True) if c["airframe"] else "",
    }
    result = _read_json(folder / "result.json")
    flight = _read_json(folder / "flight.json")
    if code == 130 or (code is not None and code < 0 and -code in (2, 15) and result is None):
        row["interrupted"] = True  # stopped from outside: not an outcome, flown again on the next run
    if result is None or flight is None:
        stderr = (folder / "stderr.txt").read_text(errors="replace").strip().splitlines()
        if code is None:
            why = f"no end after {task['timeout_s']:.0f} s of wall time: the flight process was killed"
        elif code < 0:
            why = f"the flight process was killed by signal {-code}"
        else:
            why = (result or {}).get("error") or f"the flight process exited with {code}"
        if stderr and (result or {}).get("error") is None:
            why += f" ({stderr[-1][:200]})"
        row.update(docked=False, stop_reason="crashed" if code is None or code < 0 else "error", error=why)
        return row
    row.update({k: flight.get(k) for k in ("docked", "stop_reason", "docking_time_s", "ideal_docking_time_s",
                                           "time_ratio", "final_planar_distance_m", "path_length_m",
                                           "max_command_mps", "rejections")})
    row.update(wall_time_s=flight.get("flight_wall_time_s"), error=flight.get("message") or "")
    return row


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_rows(path: Path) -> dict[int, dict[str, Any]]:
    """The rows of a ``flights.csv`` by flight, values typed back (numbers, booleans, None)."""
    rows: dict[int, dict[str, Any]] = {}
    if not path.exists():
        return rows
    with path.open(newline="", encoding="utf-8") as f:
        for raw in csv.DictReader(f):
            row = {k: _typed(k, v) for k, v in raw.items() if k in FLIGHT_COLUMNS}
            rows[int(row["flight"])] = row
    return rows


def _typed(key: str, value: str) -> Any:
    if key in ("stop_reason", "error", "airframe"):
        return value
    if value == "":
        return None
    if value in ("True", "False"):
        return value == "True"
    number = float(value)
    return int(number) if key in ("flight", "seed", "uwb_seed", "rejections") else number


def _manifest(campaign: Campaign, seed: int) -> dict[str, Any]:
    return {"campaign": campaign.to_dict(), "seed": int(seed)}


def _prepare(out: Path, campaign: Campaign, seed: int) -> None:
    """``out`` made (its parent must exist), or a folder of this same campaign and seed: a folder of
    another campaign is never written into (its rows would be mixed with ours)."""
    manifest = out / "campaign.json"
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and manifest.exists():
        theirs = _read_json(manifest)
        if theirs != json.loads(json.dumps(_manifest(campaign, seed))):
            raise OutputError(f"--out {out} holds another campaign or seed (its campaign.json differs): "
                              "give another folder, or the same campaign file and --seed")
    elif out.is_dir() and any(out.iterdir()):
        raise OutputError(f"--out {out}: a folder that is not a campaign's and not empty; give a new folder")
    try:
        out.mkdir(exist_ok=True)
        (out / "flights").mkdir(exist_ok=True)
        if not manifest.exists():
            manifest.write_text(json.dumps(_manifest(campaign, seed), indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None


def _append(path: Path, row: dict[str, Any]) -> None:
    new = not path.exists()
    with path.open("a", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=FLIGHT_COLUMNS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in FLIGHT_COLUMNS})
        f.flush()
        os.fsync(f.fileno())


def run_campaign(
    campaign: Campaign,
    flights: int,
    seed: int,
    out: str | Path,
    *,
    executor: Any = None,
    workers: int | None = None,
    sitl: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
    report: bool = True,
) -> CampaignRun:
    """Fly the flights ``0 .. flights-1`` of ``campaign`` that ``out`` does not hold yet.

    Parameters
    ----------
    campaign : Campaign
    flights, seed : int
        How many flights, and the seed their conditions are drawn from (:func:`conditions`).
    out : path
        The campaign's folder (made if missing; its parent must exist): ``campaign.json``,
        ``flights.csv``, ``flights/<i>/`` (each flight's log, JSON and SITL output), then
        ``summary.json`` and ``report.md``. Running again into it flies only the missing flights.
    executor, workers
        Where the flights run (:mod:`rangedock.analysis.executor`); each flight is a process of
        its own with its own SITL wherever it runs. Several at once need as many cores.
    sitl : path, optional
        The SITL build (ArduPilot: the folder of ``arducopter``; PX4: its tree); default as the
        launchers find it (``$RANGEDOCK_ARDUPILOT_SITL``, ``$RANGEDOCK_PX4_SITL``).
    progress : callable, optional
        ``progress(done, docked)`` after each flight ends (``done`` of the flights flown now).
    report : bool
        Write ``summary.json`` and ``report.md`` (without figures: ``rangedock campaign`` draws
        them with :mod:`rangedock.plotting.campaign` and writes the report with them).
    """
    flights = count(flights, "flights", minimum=1)
    seed = count(seed, "seed", minimum=0)
    check_executor(executor, workers)
    out = Path(out)
    if not out.parent.is_dir():
        raise OutputError(f"--out {out}: its parent folder {out.parent} does not exist")
    _prepare(out, campaign, seed)
    csv_path = out / "flights.csv"
    rows = read_rows(csv_path)
    missing = [i for i in range(flights) if i not in rows]
    namespace = namespace_available()
    if missing and not namespace:
        warnings.warn("cannot make a private network namespace here (unshare -n): each flight's SITL gets "
                      "instance ports of its own, and binds every interface", ParameterWarning, stacklevel=2)
    sitl_path = None if sitl is None else str(Path(sitl).resolve())
    tasks = [{"campaign": campaign.to_dict(), "conditions": conditions(campaign, seed, i).to_dict(),
              "folder": str((out / "flights" / str(i)).resolve()), "namespace": namespace,
              "instance": 0 if namespace else (1 + i % 50 if campaign.stack == "ardupilot" else None),
              "sitl": sitl_path, "timeout_s": _flight_timeout(campaign)} for i in missing]
    flown: list[int] = []

    def done(k: int, row: dict[str, Any]) -> None:
        if row.get("interrupted"):
            return  # not an outcome: flown again on the next run
        _append(csv_path, row)
        rows[row["flight"]] = row
        flown.append(row["flight"])
        if progress is not None:
            progress(len(flown), sum(bool(rows[i].get("docked")) for i in flown))

    map_ordered(partial(fly_one), tasks, executor=executor, workers=workers, on_result=done)
    ordered = [rows[i] for i in sorted(rows) if i < flights]
    from .campaign_report import summarize, write_report

    summary = summarize(campaign, seed, flights, ordered)
    if report:
        write_report(out, campaign, summary)
    return CampaignRun(campaign, seed, flights, out, ordered, sorted(flown), summary)
