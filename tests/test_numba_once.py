"""tests/numba_once.py: a second process that wants a kernel another is compiling waits, then loads it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numba_once
import pytest

pytest.importorskip("numba")

KERNEL = """
from numba import njit

@njit(cache=True)
def f(x):
    return x + 1
"""

#: Compiles ``kernel.f`` for an int64 (with the locks, or plainly) and prints numba's count of its
#: cache hits and misses.
CALL = """
import json, sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
if sys.argv[3] == "locked":
    import numba_once
    numba_once.install()
import kernel
kernel.f(1)
print(json.dumps({"hits": sum(kernel.f.stats.cache_hits.values()),
                  "misses": sum(kernel.f.stats.cache_misses.values())}))
"""


def _start(tmp_path: Path, mode: str) -> subprocess.Popen[str]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    return subprocess.Popen([sys.executable, "-c", CALL, str(tmp_path), str(Path(__file__).parent), mode],
                            stdout=subprocess.PIPE, text=True, env=env)


def test_a_process_waits_for_the_compile_of_another_and_loads_its_result(tmp_path):
    (tmp_path / "kernel.py").write_text(textwrap.dedent(KERNEL))
    # numba_once.key: file, module.qualname, types, and the child's cache folder and level
    key = f"{tmp_path / 'kernel.py'}:kernel.f(int64,) in {tmp_path / 'cache'} at O{os.environ['NUMBA_OPT']}"
    waiting = None
    try:
        with numba_once._locked(key):  # as a worker that is compiling kernel.f would
            waiting = _start(tmp_path, "locked")
            time.sleep(3.0)
            assert waiting.poll() is None, "it compiled while another process held the kernel's lock"
            plain = _start(tmp_path, "plain")  # the other compile: it fills the cache
            out, _ = plain.communicate(timeout=120)
            assert plain.returncode == 0 and json.loads(out) == {"hits": 0, "misses": 1}
        out, _ = waiting.communicate(timeout=120)
        assert waiting.returncode == 0
        assert json.loads(out) == {"hits": 1, "misses": 0}  # loaded what the other compiled
    finally:
        if waiting is not None and waiting.poll() is None:
            waiting.kill()
            waiting.communicate()


def test_install_is_idempotent():
    from numba.core.dispatcher import Dispatcher

    assert numba_once.install()
    before = Dispatcher.compile
    assert numba_once.install()
    assert Dispatcher.compile is before and Dispatcher.compile._rangedock_once  # wrapped once, not twice


def test_the_key_names_the_source_file_the_function_the_types_the_cache_and_the_level():
    from numba.core import config

    def f(x):
        return x

    assert numba_once.key(f, ("int64",)) == (
        f"{__file__}:{__name__}.test_the_key_names_the_source_file_the_function_the_types_the_cache_and_the_level"
        f".<locals>.f('int64',) in {os.environ['NUMBA_CACHE_DIR']} at O{os.environ['NUMBA_OPT']}")
    assert config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]


HELD_TWICE = """
import sys
sys.path.insert(0, sys.argv[1])
import numba_once
with numba_once._locked("held-key"), numba_once._locked("held-key"):  # a second flock would block
    assert "held-key" in numba_once._HELD
assert "held-key" not in numba_once._HELD
"""


def test_a_key_held_by_this_process_is_not_waited_for():
    # in a child with a timeout: a broken guard blocks on the process's own lock, and fails here
    subprocess.run([sys.executable, "-c", HELD_TWICE, str(Path(__file__).parent)], check=True, timeout=60)


def test_the_suite_compiles_at_its_level_into_a_cache_of_its_own():
    """conftest.py called numba_once.configure before numba was imported: this worker's numba, and
    the children it starts, compile at NUMBA_OPT (SUITE_OPT unless the suite was given one) into a
    folder named after the level, never into a cache a user's own runs load."""
    from numba.core import config

    assert os.environ.get(numba_once.CONFIGURED) == "1"
    level = os.environ["NUMBA_OPT"]
    cache = Path(os.environ["NUMBA_CACHE_DIR"])
    assert cache.name == f"O{level}" and int(config.OPT) == int(level) and config.CACHE_DIR == str(cache)
    root = Path(__file__).resolve().parents[1]
    assert root / "src" not in cache.parents and Path.home() / ".cache" not in cache.parents
    show = "from numba.core import config; print(int(config.OPT), config.CACHE_DIR)"
    child = subprocess.run([sys.executable, "-c", show], capture_output=True, text=True, check=True)
    assert child.stdout.split() == [str(int(level)), str(cache)]


def test_configure_names_the_cache_after_the_level_and_configures_once(monkeypatch, tmp_path):
    from numba.core import config

    for name in (numba_once.CONFIGURED, "NUMBA_OPT", "NUMBA_CACHE_DIR"):
        monkeypatch.delenv(name, raising=False)
    try:
        own = tmp_path / "own"
        assert numba_once.configure(own) == {numba_once.CONFIGURED: "1", "NUMBA_OPT": numba_once.SUITE_OPT,
                                             "NUMBA_CACHE_DIR": str(own / f"O{numba_once.SUITE_OPT}")}
        assert config.CACHE_DIR == str(own / f"O{numba_once.SUITE_OPT}")  # numba was imported: reloaded
        assert numba_once.configure(tmp_path / "other") == {}  # a worker of a configured suite
        monkeypatch.delenv(numba_once.CONFIGURED)
        monkeypatch.setenv("NUMBA_OPT", "3")  # a level given: its own folder, never the default's
        monkeypatch.setenv("NUMBA_CACHE_DIR", "users")  # relative: made absolute, for children elsewhere
        monkeypatch.chdir(tmp_path)
        got = numba_once.configure(own)
        assert got["NUMBA_OPT"] == "3" and got["NUMBA_CACHE_DIR"] == str(tmp_path / "users" / "O3")
        assert int(config.OPT) == 3
        monkeypatch.delenv(numba_once.CONFIGURED)
        monkeypatch.delenv("NUMBA_CACHE_DIR")
        blocker = tmp_path / "blocker"
        blocker.write_text("a file: no folder can be made below it")
        fallback = Path(numba_once.configure(blocker / "cache")["NUMBA_CACHE_DIR"])
        assert fallback.parent.parent.name.startswith("rangedock-suite-numba-") and fallback.name == "O3"
    finally:
        monkeypatch.undo()
        config.reload_config()  # back to the suite's settings
    assert config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
