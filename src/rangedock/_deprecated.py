"""Old import paths kept for one release: each warns once where it is used and forwards.

A module that is only such an alias sets ``__deprecated_alias__`` to its new home; the
layering test (tests/test_layers.py) ignores those modules, which exist to be deleted.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

__all__ = ["moved", "forward"]


def moved(old: str, new: str, *, stacklevel: int = 3) -> None:
    """Warn that ``old`` is now ``new`` (DeprecationWarning; goes in the next release)."""
    warnings.warn(f"{old} moved to {new}; the old name goes in the next release", DeprecationWarning,
                  stacklevel=stacklevel)


def forward(old_module: str, names: dict[str, str], name: str) -> Any:
    """Module ``__getattr__`` helper: ``names`` maps an old attribute to ``"new.module:attr"``."""
    if name not in names:
        raise AttributeError(f"module {old_module!r} has no attribute {name!r}")
    target, _, attr = names[name].partition(":")
    moved(f"{old_module}.{name}", f"{target}.{attr or name}")
    return getattr(importlib.import_module(target), attr or name)
