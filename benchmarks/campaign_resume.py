"""Issue 26's acceptance by hand: a campaign on two workers stopped by Ctrl-C after four flights,
then the same command again; prints what each step left.

    python benchmarks/campaign_resume.py OUT_DIR        # OUT_DIR is removed first

``rangedock campaign section6_wind --flights 8 --workers 2 --seed 0 --out OUT_DIR`` is started in
a session of its own; once ``flights.csv`` holds four rows the whole group gets SIGINT (a
terminal's Ctrl-C); then the flight processes left are counted and the command is run again.
"""

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path


def rows(out: Path) -> list[dict[str, str]]:
    try:
        with open(out / "flights.csv") as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def main() -> None:
    out = Path(sys.argv[1]).resolve()
    shutil.rmtree(out, ignore_errors=True)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # children hear Ctrl-C even from a background job
    cmd = [sys.executable, "-m", "rangedock", "campaign", "section6_wind", "--flights", "8", "--workers", "2",
           "--seed", "0", "--out", str(out)]
    t0 = time.time()
    p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while len(rows(out)) < 4 and p.poll() is None:
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=120)
    first = rows(out)
    print("interrupted: exit", p.returncode, "after", round(time.time() - t0), "s;", err.strip().splitlines()[-1])
    print("rows kept:", [r["flight"] for r in first])
    time.sleep(1)
    left = sum(1 for d in Path("/proc").iterdir() if d.name.isdigit() and _flies(d, out))
    print("flight processes left:", left)
    r = subprocess.run(cmd, capture_output=True, text=True)
    print("rerun: exit", r.returncode, "|", r.stderr.strip().splitlines()[0], "|", r.stdout.strip().splitlines()[0])
    final = rows(out)
    print("rows:", [(x["flight"], x["docked"], round(float(x["time_ratio"]), 3) if x["time_ratio"] else None)
                    for x in final])
    print("kept rows unchanged:", all(a == b for a, b in zip(first, final[: len(first)], strict=False)))


def _flies(proc: Path, out: Path) -> bool:
    try:
        cmd = (proc / "cmdline").read_bytes()
    except OSError:
        return False
    return b"campaign_flight" in cmd and str(out).encode() in cmd


if __name__ == "__main__":
    main()
