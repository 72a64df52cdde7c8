"""``rangedock ros2 uwb``: a UWB module on a serial port published as ``sensor_msgs/Range`` (docs/uwb.md).

One message per range of the chosen anchor, as the module sends them, on ``range`` (the
docking node's input; remap with ``-r range:=...``), sensor-data QoS, stamped with the node's
clock when the bytes were decoded, ``frame_id`` the anchor (``uwb_anchor_<id>`` unless the
``frame_id`` parameter says otherwise), ``min_range``/``max_range`` the parameters,
``radiation_type`` INFRARED (sensor_msgs/Range has no UWB type) and a field of view of 2 pi.
Following REP 117, a reading the module marks as none is NaN, one below ``min_range`` -Inf,
one beyond ``max_range`` +Inf: the docking node refuses all three as failed readings.

A port that disappears ends the node with one line and exit code 1; the docking node then
receives no range and FAULTs on its range timeout. :class:`UwbNodeConfig` (the parameters and
their checks) needs no ROS; rclpy is imported when the node is built.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError
from ..io.uwb import PROTOCOLS, UwbRange, ranges_of

__all__ = ["UWB_NODE_NAME", "UWB_PARAMETERS", "UwbNodeConfig", "range_value", "make_uwb_node", "main"]

UWB_NODE_NAME = "rangedock_uwb"

#: name: (default, description). ``anchor`` must be given.
UWB_PARAMETERS: dict[str, tuple[Any, str]] = {
    "port": ("", "the module's serial device (/dev/ttyUSB0, /dev/ttyACM0)"),
    "protocol": ("nlink", "nlink (Nooploop LinkTrack) or dwm1001 (Qorvo/Decawave)"),
    "baud": (0, "baud rate (0: the module's factory rate, nlink 921600, dwm1001 115200)"),
    "anchor": (-1, "the landmark's anchor id: NLink node id or anchor slot, DWM1001 UWB address (needed)"),
    "tag": (-1, "only ranges measured by this tag (-1: any)"),
    "frame_id": ("", "header.frame_id of the messages (\"\": uwb_anchor_<anchor>)"),
    "min_range": (0.1, "min_range of the messages [m]; a reading below is -Inf"),
    "max_range": (300.0, "max_range of the messages [m]; a reading beyond is +Inf"),
    "dwm1001_mode": ("tlv", "dwm1001: tlv polls dwm_loc_get, lec starts the shell's lec, none only listens"),
    "poll_rate": (10.0, "dwm1001 tlv: dwm_loc_get requests per second"),
    "read_period": (0.005, "seconds between two reads of the port"),
}


@dataclass(frozen=True)
class UwbNodeConfig:
    """The publisher's parameters, checked (see :data:`UWB_PARAMETERS`)."""

    port: str
    protocol: str
    baud: int | None
    anchor: int
    tag: int | None
    frame_id: str
    min_range: float
    max_range: float
    dwm1001_mode: str
    poll_rate: float
    read_period: float

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> UwbNodeConfig:
        """Raises ParameterError naming the parameter and the rule."""
        unknown = sorted(set(values) - set(UWB_PARAMETERS))
        if unknown:
            raise ParameterError(f"unknown parameter {', '.join(unknown)}; the uwb node's parameters are "
                                 + ", ".join(UWB_PARAMETERS))
        v = {k: values.get(k, d) for k, (d, _) in UWB_PARAMETERS.items()}
        if not isinstance(v["port"], str) or not v["port"]:
            raise ParameterError("parameter port must name the module's serial device, e.g. port:=/dev/ttyUSB0")
        if v["protocol"] not in PROTOCOLS:
            raise ParameterError(f"parameter protocol must be one of {', '.join(PROTOCOLS)}, got {v['protocol']!r}")
        for name in ("baud", "anchor", "tag"):
            if isinstance(v[name], bool) or not isinstance(v[name], int):
                raise ParameterError(f"parameter {name} must be an integer, got {v[name]!r}")
        if v["anchor"] < 0:
            raise ParameterError("parameter anchor must name the landmark's anchor id (>= 0), e.g. anchor:=0")
        if v["baud"] < 0 or v["tag"] < -1:
            raise ParameterError(f"parameter baud must be >= 0 and tag >= -1, got {v['baud']}, {v['tag']}")
        floats = {}
        for name in ("min_range", "max_range", "poll_rate", "read_period"):
            x = v[name]
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ParameterError(f"parameter {name} must be a finite number, got {x!r}")
            floats[name] = float(x)
        if not 0.0 <= floats["min_range"] < floats["max_range"]:
            raise ParameterError(f"parameters min_range and max_range need 0 <= min_range < max_range, got "
                                 f"{floats['min_range']:g}, {floats['max_range']:g}")
        if floats["poll_rate"] <= 0 or floats["read_period"] <= 0:
            raise ParameterError("parameters poll_rate and read_period must be > 0")
        if v["dwm1001_mode"] not in ("tlv", "lec", "none"):
            raise ParameterError(f"parameter dwm1001_mode must be tlv, lec or none, got {v['dwm1001_mode']!r}")
        if not isinstance(v["frame_id"], str):
            raise ParameterError(f"parameter frame_id must be a string, got {v['frame_id']!r}")
        return cls(port=v["port"], protocol=v["protocol"], baud=v["baud"] or None, anchor=v["anchor"],
                   tag=None if v["tag"] < 0 else v["tag"], frame_id=v["frame_id"] or f"uwb_anchor_{v['anchor']}",
                   dwm1001_mode=v["dwm1001_mode"], **floats)


def range_value(r: UwbRange, min_range: float, max_range: float) -> float:
    """The ``range`` field of a reading (REP 117): NaN for none, -Inf below ``min_range``, +Inf beyond ``max_range``."""
    if not r.valid:
        return math.nan
    if r.range_m < min_range:
        return -math.inf
    if r.range_m > max_range:
        return math.inf
    return r.range_m


def make_uwb_node(name: str = UWB_NODE_NAME) -> Any:
    """Build the publisher (rclpy initialised): parameters checked, the port opened."""
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Range

    from ..io.uwb.port import UwbPort, UwbPortLost

    class UwbNode(Node):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__(name, automatically_declare_parameters_from_overrides=True)
            values = {n: p.value for n, p in self.get_parameters_by_prefix("").items()
                      if n not in ("use_sim_time", "start_type_description_service")
                      and not n.startswith("qos_overrides.")}
            self.config = cfg = UwbNodeConfig.from_parameters(values)
            try:
                self.port = UwbPort(cfg.port, cfg.protocol, cfg.baud, dwm1001_mode=cfg.dwm1001_mode,
                                    poll_hz=cfg.poll_rate)
            except ConnectionError as exc:
                raise ParameterError(str(exc)) from None
            self.lost: str | None = None
            self.published = 0
            self._lost_error = UwbPortLost
            self._range_t = Range
            self._pub = self.create_publisher(Range, "range", qos_profile_sensor_data)
            self.create_timer(cfg.read_period, self._on_read)
            self.get_logger().info(f"uwb: {cfg.protocol} on {cfg.port} at {self.port.baud} baud, anchor {cfg.anchor}"
                                   f" -> range (frame {cfg.frame_id})")

        def _on_read(self) -> None:
            if self.lost is not None:
                return
            cfg = self.config
            try:
                frames = self.port.read_frames()
            except self._lost_error as exc:
                self.lost = str(exc)
                return
            for r in ranges_of(frames, cfg.anchor, cfg.tag):
                msg = self._range_t()
                msg.header.stamp = self.get_clock().now().to_msg()
                msg.header.frame_id = cfg.frame_id
                msg.radiation_type = self._range_t.INFRARED
                msg.field_of_view = 2.0 * math.pi
                msg.min_range = cfg.min_range
                msg.max_range = cfg.max_range
                msg.range = range_value(r, cfg.min_range, cfg.max_range)
                self._pub.publish(msg)
                self.published += 1

        def destroy_node(self) -> None:
            port = getattr(self, "port", None)  # None when the parameters or the port were refused
            if port is not None:
                port.close()
            super().destroy_node()

    return UwbNode()


def main(args: Sequence[str] | None = None) -> int:
    """Run the publisher until Ctrl-C/SIGTERM/SIGHUP (0) or until its port is lost (one line, 1)."""
    from .node import spin

    node = spin(make_uwb_node, args, done=lambda n: n.lost is not None, period=0.05)
    if node is not None and node.lost is not None:
        print(f"rangedock ros2 uwb: {node.lost}; no more ranges are published ({node.published} were)",
              file=sys.stderr)
        return 1
    return 0
