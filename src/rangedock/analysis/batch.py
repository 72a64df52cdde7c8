"""Deprecated: ``rangedock.analysis.batch`` moved to ``rangedock.sim.batch`` (goes in the next release)."""

from __future__ import annotations

from .._deprecated import moved

__deprecated_alias__ = "rangedock.sim.batch"

moved(__name__, __deprecated_alias__)

from ..sim.batch import *  # noqa: E402, F403
