"""Deprecated: ``rangedock.analysis.backends`` moved to ``rangedock.analysis.executor`` (goes in the next release)."""

from __future__ import annotations

from .._deprecated import moved

__deprecated_alias__ = "rangedock.analysis.executor"

moved(__name__, __deprecated_alias__)

from .executor import *  # noqa: E402, F403
