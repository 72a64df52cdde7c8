"""``rangedock ros2``: run the ROS 2 docking node (needs rclpy: a sourced ROS 2 install).

Start the docking node: it subscribes to range (sensor_msgs/Range) and odom (nav_msgs/Odometry),
runs the navigator at the period T and publishes cmd_vel (geometry_msgs/TwistStamped),
~/landmark (geometry_msgs/PointStamped), ~/status (diagnostic_msgs/DiagnosticArray) and ~/input
(std_msgs/Float64MultiArray: what the navigator was fed). Parameters are ROS parameters:
rangedock ros2 --ros-args -p scenario:=section6_experiment -p relative_height:=-1.5
"""

from __future__ import annotations

import argparse
import math

from ._common import command, exit_codes

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = command(
        subparsers, "ros2", __doc__,
        epilog="--parameters lists the parameters without starting ROS. Stops on Ctrl-C (exit 0). " + exit_codes())
    p.add_argument("node", nargs="?", choices=("docking", "uwb"), default="docking",
                   help="docking (default): the docking node; uwb: a UWB module on a serial port published as "
                   "sensor_msgs/Range on range (rangedock ros2 uwb --ros-args -p port:=/dev/ttyUSB0 -p protocol:=nlink "
                   "-p anchor:=0; docs/uwb.md)")
    p.add_argument("--parameters", action="store_true", help="list the node's parameters and defaults, and exit")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None, metavar="...",
                   help="ROS arguments (-p NAME:=VALUE, -r FROM:=TO, --params-file FILE, ...), to the end")
    p.set_defaults(func=run)


def _default(value: object) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "(unset)"
    if value == "" or (isinstance(value, int) and not isinstance(value, bool) and value == 0):
        return "(unset)"
    return str(value).lower() if isinstance(value, bool) else str(value)


def run(args: argparse.Namespace) -> int:
    if args.node == "uwb":
        from ..ros.uwb_node import UWB_PARAMETERS as parameters
    else:
        from ..ros.core import PARAMETERS as parameters
    if args.parameters:
        width = max(len(n) for n in parameters)
        for name, (default, description) in parameters.items():
            print(f"{name:<{width}}  {_default(default):<9}  {description}")
        return 0
    from ..ros.node import require_rclpy

    require_rclpy()
    if args.node == "uwb":
        from ..ros.uwb_node import main
    else:
        from ..ros.node import main
    return main(["--ros-args", *args.ros_args] if args.ros_args is not None else [])
