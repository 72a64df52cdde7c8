"""Rebuild lias_fast_tag0_slice_ranges.csv from the full LIAS file in ../shared (not needed in CI).

Usage (from the repository root): python tests/data/lias/make_slice.py
Keeps anchors 1 and 5, the first 60 s, every 5th range of each anchor (about 20 Hz).
"""

import os
from pathlib import Path

root = Path(__file__).resolve().parents[3]
shared = Path(os.environ.get("RANGEDOCK_SHARED", root.parent / "shared"))
src = shared / "data" / "uwb" / "lias" / "lias_fast_tag0_ranges.csv"
dst = Path(__file__).with_name("lias_fast_tag0_slice_ranges.csv")
lines = src.read_text().splitlines()
header, rows = lines[0], lines[1:]
count = {"1": 0, "5": 0}
out = [header]
for row in rows:
    fields = row.split(",")
    if float(fields[0]) > 60.0:
        break
    a = fields[2]
    if a in count:
        if count[a] % 5 == 0:
            out.append(row)
        count[a] += 1
dst.write_text("\n".join(out) + "\n")
print(f"wrote {len(out) - 1} rows to {dst}")
