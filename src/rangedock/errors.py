"""Exceptions and warnings of rangedock.

Both errors subclass :class:`ValueError` (as python-control's ``ControlDimension`` does), so
code that already catches ``ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = ["ParameterError", "MeasurementError", "ParameterWarning", "ScenarioError", "LogError", "LinkError",
           "OutputError"]


class ParameterError(ValueError):
    """A parameter breaks a rule: a type, a range, or a condition of the paper.

    The message names the value, the rule (by its equation or assumption number where it is
    one of the paper's) and the value that would satisfy it.
    """


class MeasurementError(ValueError):
    """A measurement of the wrong shape or type: a programming error, raised at once.

    A reading of the right shape but a bad value (NaN, inf, a negative range) is *not* an
    error: the navigator rejects it in flight and counts it (see ``DockingNavigator``).
    """


class ScenarioError(ValueError):
    """A scenario file or table that cannot be turned into a scenario."""


class LogError(ValueError):
    """A recorded log that cannot be read or replayed: a missing column, time running backwards,
    an empty file, an anchor the log does not hold. The message names the file, the row or
    column, and what the log should contain (see docs/log-format.md)."""


class OutputError(ValueError):
    """An output rangedock will not write: it is an input of the same command or another of its
    outputs, its folder does not exist, or it is a folder, a socket or a file where the other is
    needed. Raised before any work; the message names the path (and the input it would replace)."""


class LinkError(ConnectionError):
    """A vehicle link that cannot be opened or has failed: no connection, no heartbeat, a
    command the autopilot refused (arming, mode), the heartbeat lost in flight. A
    ``ConnectionError`` (so an ``OSError``): the message names the connection and what failed."""


class ParameterWarning(UserWarning):
    """Parameters outside the region where the paper's proof holds (``enforce_conditions=False``)."""
