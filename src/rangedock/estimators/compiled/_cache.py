"""Keep numba's caches of the compiled cores consistent with their sources.

numba keys the cache of a ``cache=True`` function on the source of its own file, while the code
it caches includes the functions it calls from other files. The cores call across the modules
of this package (and compile in :mod:`rangedock.estimators.constants`), so an edit of one module
would leave the others' cached callers running the old code. :func:`refresh`, called once when
the package is imported, hashes those sources and, when the hash differs from the one stamped
beside the cache, drops the index of every cached dispatcher of the package (the next call
compiles afresh and caches that).
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any

_MARKER = "compiled.sources.sha256"


def _sources() -> list[Path]:
    here = Path(__file__).resolve().parent
    return [*sorted(here.glob("*.py")), here.parent / "constants.py"]


def _dispatchers() -> list[Any]:
    package = __name__.rpartition(".")[0]
    out = []
    for name, module in list(sys.modules.items()):
        if module is None or not (name == package or name.startswith(package + ".")):
            continue
        for obj in vars(module).values():
            cache = getattr(obj, "_cache", None)
            if getattr(obj, "__module__", None) == name and hasattr(cache, "flush") and \
                    getattr(cache, "_cache_path", None):
                out.append(obj)
    return out


def refresh() -> None:
    """Drop the package's cached dispatchers if its sources changed since they were cached."""
    try:
        digest = hashlib.sha256()
        for path in _sources():
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
        stamp = digest.hexdigest()
        dispatchers = _dispatchers()
        if not dispatchers:
            return
        marker = Path(dispatchers[0]._cache._cache_path) / _MARKER
        if marker.is_file() and marker.read_text().strip() == stamp:
            return
        for d in dispatchers:
            d._cache.flush()
        marker.write_text(stamp + "\n")
    except (AttributeError, OSError):  # another numba, a read-only cache, a sourceless install
        return
