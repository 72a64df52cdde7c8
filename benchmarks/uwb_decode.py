"""Cost per frame of the UWB decoders in Python (JSON on stdout).

A stream of each frame type a module sends in flight (LinkTrack NodeFrame2 and NodeFrame3 with
four anchors, TagFrame0, AnchorFrame0 with two tags; DWM1001 ``dwm_loc_get`` with four anchors
and ``lec`` lines), built by the protocol encoders of ``rangedock.io.uwb``, is fed to a fresh
decoder in reads of 64 bytes (a serial port's pace), and the CPU time (``time.process_time``:
other processes on a shared machine do not count) per decoded frame is reported, the minimum over
``--repeats`` rounds (load only ever adds time). Issue 24's target: at most 10 us per frame in
Python on this machine (a 100 Hz module then costs under 0.1 % of a core); ``meets_target`` says
it per frame type, and ``worst_us_per_frame`` for the in-flight types (NodeFrame2/3, TagFrame0,
dwm_loc_get, lec).

    PYTHONPATH=src python benchmarks/uwb_decode.py [--frames 20000] [--repeats 5] \
        [--out benchmarks/results/uwb_decode.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

from rangedock.io.uwb import decoder
from rangedock.io.uwb.dwm1001 import encode_lec_line, encode_loc_get_response
from rangedock.io.uwb.nlink import encode_anchor_frame0, encode_node_frame2, encode_node_frame3, encode_tag_frame0

TARGET_US = 10.0
IN_FLIGHT = ("node_frame2", "node_frame3", "tag_frame0", "dwm_loc_get", "lec")


def streams(n: int) -> dict[str, tuple[str, bytes]]:
    """(protocol, n frames of one type back to back) by frame type."""
    anchors = [(1, a, 3.0 + 0.5 * a, -88.0, -80.0) for a in range(4)]
    dwm = [(0x1A00 + a, 3.0 + 0.5 * a, 90, (1.0 * a, 0.0, 2.0)) for a in range(4)]

    def rep(make: Any) -> bytes:
        return b"".join(make(k) for k in range(n))

    return {
        "node_frame2": ("nlink", rep(lambda k: encode_node_frame2(anchors, system_time_ms=k))),
        "node_frame3": ("nlink", rep(lambda k: encode_node_frame3(anchors, system_time_ms=k))),
        "tag_frame0": ("nlink", rep(lambda k: encode_tag_frame0([3.0, 3.5, 4.0, 4.5], system_time_ms=k))),
        "anchor_frame0": ("nlink", rep(lambda k: encode_anchor_frame0([(0, [3.0, 3.5]), (1, [4.0])],
                                                                         system_time_ms=k))),
        "dwm_loc_get": ("dwm1001", rep(lambda k: encode_loc_get_response(dwm))),
        "lec": ("dwm1001", rep(lambda k: encode_lec_line(dwm, position_m=(1.0, 1.0, 0.5)))),
    }


def measure(protocol: str, data: bytes, chunk: int = 64) -> tuple[float, int]:
    dec = decoder(protocol)
    view = memoryview(data)
    frames = 0
    c0 = time.process_time()
    for i in range(0, len(data), chunk):
        frames += len(dec.feed(view[i:i + chunk]))
    frames += len(dec.flush())
    return time.process_time() - c0, frames


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000, help="frames of each type per round (default 20000)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None, metavar="FILE", help="also write the report here")
    args = ap.parse_args(argv)
    data = streams(args.frames)
    best: dict[str, float] = {}
    sizes: dict[str, int] = {}
    for _ in range(args.repeats):
        for name, (protocol, raw) in data.items():
            cpu, frames = measure(protocol, raw)
            if frames != args.frames:
                raise SystemExit(f"{name}: decoded {frames} of {args.frames} frames")
            best[name] = min(best.get(name, float("inf")), cpu / frames * 1e6)
            sizes[name] = len(raw) // frames
    rows = {name: {"us_per_frame": round(us, 3), "bytes_per_frame": sizes[name], "meets_target": us <= TARGET_US}
            for name, us in best.items()}
    worst = max(best[n] for n in IN_FLIGHT)
    report = {"target_us_per_frame": TARGET_US, "frames_per_type": args.frames, "repeats": args.repeats,
              "chunk_bytes": 64, "frame_types": rows, "worst_us_per_frame": round(worst, 3),
              "meets_target": worst <= TARGET_US, "python": sys.version.split()[0],
              "load_average": [round(x, 2) for x in os.getloadavg()]}
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return report


if __name__ == "__main__":
    main()
