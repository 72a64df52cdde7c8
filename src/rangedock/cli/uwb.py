"""``rangedock uwb``: UWB modules (Nooploop LinkTrack, Qorvo DWM1001): decode a capture, record a
port, bridge ranges to the autopilot.

Decode, record and bridge the ranges of a UWB module on a serial port: Nooploop LinkTrack
(NLink: NodeFrame2, NodeFrame3, TagFrame0, AnchorFrame0) or Qorvo/Decawave DWM1001 (dwm_loc_get
TLV, shell lec). docs/uwb.md has the wiring, baud rates and module settings.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from typing import Any

from ._common import CLIError, Outputs, command, exit_codes

__all__ = ["register", "run_decode", "run_record", "run_bridge"]

PROTOCOLS = ("nlink", "dwm1001")


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(
        subparsers, "uwb", __doc__,
        epilog=exit_codes("the port or the autopilot's link was lost (record, bridge)"))
    sub = p.add_subparsers(dest="uwb_command", metavar="ACTION", required=True)

    d = sub.add_parser("decode", help="decode a capture file to JSON lines and/or the range log's CSV",
                       description="Decode a capture (raw bytes as read from the port, e.g. by 'uwb record'): one "
                       "JSON line per frame and a last line of counts (frames by type, unknown frames, bad "
                       "checksums, impossible lengths, malformed lines, skipped bytes); --csv writes the ranges "
                       "in the range log's columns t_s, range_m, anchor_id, tag_id and the RSSI. Without --json "
                       "the JSON lines go to stdout.")
    d.add_argument("capture", type=Path, metavar="CAPTURE")
    d.add_argument("--protocol", required=True, choices=PROTOCOLS)
    d.add_argument("--json", type=Path, default=None, metavar="FILE", help="JSON lines here (default: stdout)")
    d.add_argument("--csv", type=Path, default=None, metavar="FILE", help="ranges as CSV here")
    d.add_argument("--rate", type=float, default=10.0, metavar="HZ",
                   help="update rate placing frames without a clock (DWM1001) on t_s (default 10)")
    d.set_defaults(func=run_decode)

    def port_args(q: argparse.ArgumentParser) -> None:
        q.add_argument("--port", required=True, metavar="DEVICE", help="serial device: /dev/ttyUSB0, /dev/ttyACM0")
        q.add_argument("--protocol", required=True, choices=PROTOCOLS)
        q.add_argument("--baud", type=int, default=None,
                       help="baud rate (default: the module's factory rate, nlink 921600, dwm1001 115200)")
        q.add_argument("--dwm1001-mode", default="tlv", choices=("tlv", "lec", "none"),
                       help="DWM1001: tlv polls dwm_loc_get over the UART API (default), lec starts the shell's lec "
                       "output, none only listens")
        q.add_argument("--poll-rate", type=float, default=10.0, metavar="HZ",
                       help="DWM1001 tlv: dwm_loc_get requests per second (default 10)")

    r = sub.add_parser("record", help="record the raw bytes of a module's port to a file",
                       description="Copy the raw bytes of the port to a file (flushed as they come) until "
                       "--duration, Ctrl-C or SIGTERM; decode it later with 'rangedock uwb decode'. A port that "
                       "disappears ends it with one line and exit 1 (what was read is kept).")
    port_args(r)
    r.add_argument("--out", required=True, type=Path, metavar="FILE")
    r.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S wall seconds")
    r.set_defaults(func=run_record)

    from ..vehicle.uwb import BRIDGE_COMPONENT_ID, BRIDGE_ORIENTATION, BRIDGE_SYSTEM_ID

    b = sub.add_parser("bridge", help="send each range of one anchor to the autopilot as MAVLink DISTANCE_SENSOR",
                       description="Read the module, and send each range of --anchor as it arrives to the autopilot "
                       "at --connect as DISTANCE_SENSOR (current_distance in cm, stamped on the bridge's clock, "
                       "signal_quality from the RSSI, 1 = invalid for a reading the module marks as none); then "
                       "'rangedock fly --range-source mavlink --sensor-id N' docks on it. A port that disappears "
                       "ends the bridge with one line and exit 1: the autopilot side sees no more ranges and fly "
                       "FAULTs on its range timeout and hovers.",
                       epilog=exit_codes("the port or the link was lost") + " Ctrl-C or SIGTERM end it with 0.")
    port_args(b)
    b.add_argument("--anchor", required=True, type=lambda s: int(s, 0), metavar="ID",
                   help="the anchor (the landmark): NLink node id or anchor slot, DWM1001 UWB address (0x1a2b)")
    b.add_argument("--tag", type=lambda s: int(s, 0), default=None, metavar="ID",
                   help="only ranges measured by this tag (a console or anchor reporting several tags)")
    b.add_argument("--connect", required=True, metavar="URL",
                   help="pymavlink connection to the autopilot or a MAVLink router: /dev/ttyACM1,921600, "
                   "udpout:127.0.0.1:14555, tcp:127.0.0.1:5762")
    b.add_argument("--sensor-id", type=int, default=0, help="DISTANCE_SENSOR id (default 0; fly's --sensor-id)")
    b.add_argument("--system-id", type=int, default=BRIDGE_SYSTEM_ID,
                   help=f"the bridge's MAVLink system id (default {BRIDGE_SYSTEM_ID}: a component of the vehicle)")
    b.add_argument("--component-id", type=int, default=BRIDGE_COMPONENT_ID,
                   help=f"the bridge's MAVLink component id (default {BRIDGE_COMPONENT_ID}, "
                   "MAV_COMP_ID_ONBOARD_COMPUTER, as fly --sensor-component expects by default)")
    b.add_argument("--orientation", type=int, default=BRIDGE_ORIENTATION,
                   help=f"DISTANCE_SENSOR orientation (default {BRIDGE_ORIENTATION}, MAV_SENSOR_ROTATION_CUSTOM: no "
                   "autopilot rangefinder or proximity backend takes it)")
    b.add_argument("--min-distance", type=float, default=0.1, metavar="M", help="min_distance sent [m] (default 0.1)")
    b.add_argument("--max-distance", type=float, default=300.0, metavar="M",
                   help="max_distance sent [m] (default 300; readings beyond are invalid)")
    b.add_argument("--covariance", type=int, default=255,
                   help="DISTANCE_SENSOR covariance [cm^2] (default 255: unknown)")
    b.add_argument("--signing-key", default=None, metavar="FILE",
                   help="MAVLink 2 signing: the passphrase file of the vehicle's key (as rangedock fly --signing-key)")
    b.add_argument("--json", type=Path, default=None, metavar="FILE",
                   help="at the end: frames, messages sent, invalid ones, the decoder's counts")
    b.set_defaults(func=run_bridge)


def run_decode(args: argparse.Namespace) -> int:
    from ..io.uwb import decode_bytes, write_frames_json, write_ranges_csv

    if not args.rate > 0:
        raise CLIError(f"--rate must be a positive number of Hz, got {args.rate:g}")
    with Outputs() as out:  # the output rule: declared (and checked) before any work
        out.input("CAPTURE", args.capture)
        json_to = None if args.json is None else out.file(args.json, "--json")
        csv_to = None if args.csv is None else out.file(args.csv, "--csv")
        frames, counts = decode_bytes(args.capture.read_bytes(), args.protocol)
        if json_to is not None:
            write_frames_json(frames, counts, json_to)
        if csv_to is not None:
            write_ranges_csv(frames, csv_to, rate_hz=args.rate, source=args.capture.name)
    if args.json is None:
        for f in frames:
            print(json.dumps(f.to_dict(), allow_nan=False))
        print(json.dumps(counts.to_dict()))
    else:
        c = counts.to_dict()["counts"]
        print(f"{len(frames)} frames ({', '.join(f'{k} {v}' for k, v in c['frames'].items()) or 'none'}); "
              f"unknown {sum(c['unknown_frames'].values())}, bad checksum {c['bad_checksum']}, bad length "
              f"{c['bad_length']}, malformed {c['malformed']}, skipped bytes {c['skipped_bytes']} "
              f"(and {c['joined_bytes']} before the first frame)", file=sys.stderr)
    return 0


class _Stop:
    """Set by SIGTERM/SIGHUP (Ctrl-C is KeyboardInterrupt): the loops end cleanly."""

    def __init__(self) -> None:
        self.flag = False
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, self._set)

    def _set(self, *_: Any) -> None:
        self.flag = True

    def __call__(self) -> bool:
        return self.flag


def _open_port(args: argparse.Namespace) -> Any:
    from ..errors import LinkError
    from ..vehicle.uwb import UwbPort

    try:
        return UwbPort(args.port, args.protocol, args.baud, dwm1001_mode=args.dwm1001_mode, poll_hz=args.poll_rate)
    except LinkError as exc:
        raise CLIError(str(exc)) from None


def run_record(args: argparse.Namespace) -> int:
    from ..vehicle.uwb import UwbPortLost, record

    if args.duration is not None and not args.duration > 0:
        raise CLIError(f"--duration must be a positive number of seconds, got {args.duration:g}")
    from .._outputs import check_stream_target, same_file

    # written as it comes (a kill keeps what was read), under the output rule otherwise
    if same_file(args.out, args.port):
        raise CLIError(f"--out {args.out} is the port {args.port}; give a capture file")
    dest = check_stream_target(args.out, "--out")
    port = _open_port(args)
    stop = _Stop()
    written = 0
    try:
        with port, open(dest, "wb") as fh:
            try:
                written = record(port, fh, duration=args.duration, stop=stop)
            except KeyboardInterrupt:
                written = port.bytes_read
    except UwbPortLost as exc:
        print(f"rangedock uwb record: {exc} ({port.bytes_read} bytes kept in {args.out})", file=sys.stderr)
        return 1
    print(f"{written} bytes from {args.port} in {args.out}", file=sys.stderr)
    return 0


def run_bridge(args: argparse.Namespace) -> int:
    from ..errors import LinkError, ParameterError
    from ..vehicle.uwb import BridgeStats, UwbPortLost, bridge

    with Outputs() as check:  # the --json file is checked before the bridge starts, written at its end
        check.input("--port", args.port)
        if args.json is not None:
            check.file(args.json, "--json")
        check.discard()
    key = None
    if args.signing_key is not None:
        from ..vehicle.signing import SigningKey

        try:
            key = SigningKey.from_file(args.signing_key)
        except ParameterError as exc:
            raise CLIError(f"--signing-key: {exc}") from None
    port = _open_port(args)
    stop = _Stop()
    stats = BridgeStats()
    code = 0
    try:
        with port:
            try:
                bridge(port, args.connect, args.anchor, tag=args.tag, sensor_id=args.sensor_id,
                       system_id=args.system_id, component_id=args.component_id, orientation=args.orientation,
                       min_distance_m=args.min_distance, max_distance_m=args.max_distance,
                       covariance=args.covariance, stats=stats, stop=stop, signing_key=key)
            except KeyboardInterrupt:
                pass
    except ParameterError as exc:
        raise CLIError(str(exc)) from None
    except UwbPortLost as exc:
        print(f"rangedock uwb bridge: {exc}; no more ranges are sent ({stats.sent} were)", file=sys.stderr)
        code = 1
    except LinkError as exc:
        print(f"rangedock uwb bridge: {exc} ({stats.sent} ranges were sent)", file=sys.stderr)
        code = 1
    if args.json is not None:
        with Outputs() as out:
            out.input("--port", args.port)
            out.write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(stats.to_dict(), indent=2) + "\n"),
                      "--json")
    return code
