"""One numba compile per kernel for the whole suite, however many workers want it at once.

numba keeps what it compiles on disk (``cache=True``), and the xdist workers share that cache.
It does not stop two processes from compiling the same kernel at the same time, though. From a
fresh clone, a worker that starts ``estimators/test_compiled.py`` while another is compiling
the estimator cores for ``analysis/test_montecarlo.py`` compiles all of them again, about 100
core-seconds for nothing, depending on which worker reaches them first.

:func:`install` makes a cached dispatcher's compile of one signature hold an exclusive
``flock`` on a file named after (source file, function, signature), :func:`key`. A second
process waits, then finds the first one's result in the cache and loads it. Nested compiles (a
kernel's callees) each take their own lock in the callers-first order of the call graph, which
has no cycles, so two workers cannot deadlock; within a process numba's own compiler lock is
taken first, and a key the process already holds is not taken again. A process that dies
releases its locks with its files. Only the suite's own processes take the locks;
rangedock itself is not changed.

:func:`configure` sets the level the suite compiles at and its own cache folder;
:func:`log_compiles` logs each compile for ``benchmarks/suite_compile.py``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: Where the lock files are: one per :func:`key`, shared by every run on the machine.
LOCKS = Path(tempfile.gettempdir()) / f"rangedock-numba-compile-{os.getuid()}"


#: The keys this process holds (a nested compile of the same key, as a kernel calling another
#: of the same module and name would make, must not wait on its own lock).
_HELD: set[str] = set()


@contextlib.contextmanager
def _locked(key: str) -> Iterator[None]:
    if key in _HELD:
        yield
        return
    path = LOCKS / hashlib.sha1(key.encode()).hexdigest()
    try:
        LOCKS.mkdir(exist_ok=True)
        f = open(path, "a")  # noqa: SIM115 - closed below
    except OSError:  # no writable temporary folder: compile unlocked, as numba alone would
        yield
        return
    with f:
        fcntl.flock(f, fcntl.LOCK_EX)
        _HELD.add(key)
        try:
            yield
        finally:
            _HELD.discard(key)
            fcntl.flock(f, fcntl.LOCK_UN)


def key(func: Any, args: tuple[Any, ...]) -> str:
    """The lock's name for a compile of ``func`` for ``args``: its source file, module, name and
    argument types, and the cache folder and level this process compiles for. The file keeps the
    suites of two checkouts apart, the folder and the level two suites of one checkout with caches
    of their own (a ``--fresh-cache`` timing beside the developer's run): neither would find the
    other's result in its cache."""
    from numba.core import config

    return (f"{func.__code__.co_filename}:{func.__module__}.{func.__qualname__}{args}"
            f" in {config.CACHE_DIR or '(numba default)'} at O{int(config.OPT)}")


#: LLVM's optimisation level of the suite's compiles where ``NUMBA_OPT`` does not say (numba's
#: default is 3). The suite checks what the kernels compute, not how fast they run; from an empty
#: cache the quick loop took 521 s of CPU at 1 and 630 s at 3
#: (``benchmarks/results/suite_time_quick_cold_O{1,3}.json``). At 0 numba 0.68 caches none of the
#: batch kernels ("Cannot cache compiled function ... as it uses dynamic globals"), so every
#: process would compile them again.
SUITE_OPT = "1"

#: Set (to "1") by :func:`configure` in the process that configured the suite: its xdist workers
#: and their children inherit the settings, and a second call changes nothing.
CONFIGURED = "RANGEDOCK_SUITE_NUMBA"


def suite_cache(base: Path, level: str) -> Path:
    """The cache folder of the suite's kernels at ``level``: ``base/O<level>``."""
    return base / f"O{level}"


def configure(cache: Path) -> dict[str, str]:
    """Compile the suite's kernels at ``NUMBA_OPT`` (:data:`SUITE_OPT` where it is not set), into a
    cache folder named after that level: ``O<level>`` inside a ``NUMBA_CACHE_DIR`` the suite is
    given, else inside ``cache`` (the checkout's ``.numba_cache``, which git ignores; the system's
    temporary folder where it cannot be made). numba's cache index does not record the level, so
    the suite's kernels never go where a user's own runs would load them (next to the sources,
    ``~/.cache/numba``), and two levels never share a folder. Call before numba is imported; the
    suite's children inherit it, but for the tests that start rangedock with an environment of
    their own (``tests/cli/test_errors.py``). Returns what it set ({} when already configured)."""
    if os.environ.get(CONFIGURED):
        return {}
    level = os.environ.get("NUMBA_OPT") or SUITE_OPT
    given = os.environ.get("NUMBA_CACHE_DIR")
    base = Path(given).resolve() if given else _writable_or_temporary(cache)
    settings = {CONFIGURED: "1", "NUMBA_OPT": level, "NUMBA_CACHE_DIR": str(suite_cache(base, level))}
    os.environ.update(settings)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba already imported (by a plugin): it read the environment then
        config.reload_config()  # type: ignore[attr-defined]
    return settings


def _writable_or_temporary(cache: Path) -> Path:
    from rangedock.cli import _writable  # the command line's own test of a numba cache folder

    if _writable(cache):
        return cache
    # a read-only checkout: a folder of the machine's, one per checkout
    tag = hashlib.sha1(str(cache).encode()).hexdigest()[:12]
    return Path(tempfile.gettempdir()) / f"rangedock-suite-numba-{os.getuid()}" / tag


#: Set to a folder, the suite's processes each append one JSON line per numba compile to a file of
#: their own there (:func:`log_compiles`); ``benchmarks/suite_compile.py`` adds them up.
LOG_VARIABLE = "RANGEDOCK_COMPILE_LOG"


def log_compiles(folder: str | os.PathLike[str] | None) -> bool:
    """Log every compile this process makes (not the loads from the cache, not the waits for a
    lock) to ``folder/compile-<pid>.jsonl``: the function, its argument types, whether it compiled
    (``ok``: numba also tries types that fail, an overload resolution, say), the process's CPU
    seconds over the compile (another thread's work in them too) less those of the compiles nested
    in it (``own_s``), with them (``with_nested_s``), and the test running
    (``PYTEST_CURRENT_TEST``). None or "": nothing is logged."""
    if not folder:
        return False
    try:
        from numba.core.dispatcher import _FunctionCompiler
    except ImportError:
        return False
    original = _FunctionCompiler.compile
    if getattr(original, "_rangedock_logged", False):
        return True
    Path(folder).mkdir(parents=True, exist_ok=True)
    out = open(Path(folder) / f"compile-{os.getpid()}.jsonl", "a", buffering=1)  # noqa: SIM115 - for the process
    nested: list[float] = []

    def compile(self: Any, args: Any, return_type: Any) -> Any:
        nested.append(0.0)
        start = time.process_time()
        ok = False
        try:
            result = original(self, args, return_type)
            ok = True
            return result
        finally:
            spent = time.process_time() - start
            inner = nested.pop()
            if nested:
                nested[-1] += spent
            out.write(json.dumps({"function": f"{self.py_func.__module__}.{self.py_func.__qualname__}",
                                  "types": str(tuple(args)), "ok": ok, "own_s": round(spent - inner, 4),
                                  "with_nested_s": round(spent, 4),
                                  "test": os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" (", 1)[0]}) + "\n")

    compile._rangedock_logged = True  # type: ignore[attr-defined]
    _FunctionCompiler.compile = compile  # type: ignore[method-assign]
    return True


def install() -> bool:
    """Wrap ``numba``'s ``Dispatcher.compile`` (once per process); False where numba is absent
    or its dispatcher has no such method (the suite then runs without the locks)."""
    try:
        from numba.core import sigutils
        from numba.core.caching import NullCache
        from numba.core.compiler_lock import global_compiler_lock
        from numba.core.dispatcher import Dispatcher
    except ImportError:
        return False
    original = getattr(Dispatcher, "compile", None)
    if original is None:
        return False
    if getattr(original, "_rangedock_once", False):
        return True

    def compile(self: Any, sig: Any) -> Any:
        if isinstance(getattr(self, "_cache", None), NullCache):
            return original(self, sig)  # not cached on disk: nothing another process could reuse
        args, _ = sigutils.normalize_signature(sig)
        if tuple(args) in self.overloads:
            return original(self, sig)
        # numba's own (re-entrant) lock first, as the compile takes it: threads of one process
        # then meet there, and a file lock is only ever waited for across processes.
        with global_compiler_lock, _locked(key(self.py_func, tuple(args))):
            return original(self, sig)  # which first looks in the cache the other process filled

    compile._rangedock_once = True  # type: ignore[attr-defined]
    Dispatcher.compile = compile
    return True
