"""Deprecated: ``rangedock.analysis.reproduce`` moved to ``rangedock.paper.reproduce`` (goes in the next release)."""

from __future__ import annotations

from .._deprecated import moved

__deprecated_alias__ = "rangedock.paper.reproduce"

moved(__name__, __deprecated_alias__)

from ..paper.reproduce import *  # noqa: E402, F403
