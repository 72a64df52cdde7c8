"""Range-log formats: reading and writing the logs that replay and the simulator exchange (docs/log-format.md).

:func:`read_range_log` reads any of them (a CSV log, a ROS 1 or ROS 2 bag, a PX4 ULog, chosen by
:func:`log_kind`) as one :class:`~rangedock.io.logs.RangeLog`; ``logs``, ``bags`` and ``ulog`` hold
the readers of each format and the writers, ``uwb`` the UWB modules' byte protocols.
"""

from __future__ import annotations

from .logs import RangeLog
from .readers import log_kind, read_range_log

__all__ = ["RangeLog", "log_kind", "read_range_log"]
