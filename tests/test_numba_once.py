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
    key = f"{tmp_path / 'kernel.py'}:kernel.f(int64,)"  # numba_once.key: file, module.qualname, types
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


def test_the_key_names_the_source_file_the_function_and_the_types():
    def f(x):
        return x

    assert numba_once.key(f, ("int64",)) == (f"{__file__}:{__name__}.test_the_key_names_the_source_file_the_function"
                                             "_and_the_types.<locals>.f('int64',)")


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
