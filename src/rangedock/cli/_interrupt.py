"""Ctrl-C (SIGINT) and SIGTERM are never lost while a command runs (issue 22).

Python turns SIGINT into a KeyboardInterrupt at the next bytecode; when that bytecode belongs to
a finalizer or a weakref callback (``WeakSet._remove`` when a thread or a figure is collected),
the exception is printed as "Exception ignored in ..." and dropped, and the command ran on to
exit 0. Here a signal also sets a flag, and a KeyboardInterrupt that reaches
``sys.unraisablehook`` is posted again to the main thread (``_thread.interrupt_main``, from a
helper thread 20 ms later), where it lands once the finalizer has returned. The outputs check
the flag before they are put in place (:func:`check`), and ``main`` returns 130 (143 for
SIGTERM) when it is set.

Only while :func:`installed` is active; the handlers a caller had are restored afterwards.
"""

from __future__ import annotations

import _thread
import contextlib
import signal
import sys
import threading
import time
from collections.abc import Iterator
from types import FrameType
from typing import Any


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``with`` block cleans up; exit code 143."""


_arrived: list[int] = []  # the signals that arrived during this command (process-wide by nature)
#: Held while the helper thread posts an interrupt, and while the command marks itself ending: a
#: post never lands after the command has already taken its interrupt (it would be a second one).
_lock = threading.Lock()
_ending: list[bool] = [False]


def _on_signal(signum: int, frame: FrameType | None) -> None:
    _arrived.append(signum)
    if _ending[0]:
        return  # the command is already ending on an interrupt: noted, not raised again
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def interrupted() -> int | None:
    """The signal number that arrived during the command, or None."""
    return _arrived[-1] if _arrived else None


def ending() -> None:
    """The command has taken its interrupt and is ending: later signals (or a posted one) are noted,
    not raised again."""
    with _lock:
        _ending[0] = True


def check() -> None:
    """Raise the interrupt again if one arrived (and was swallowed somewhere)."""
    signum = interrupted()
    if signum is not None:
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


@contextlib.contextmanager
def installed() -> Iterator[None]:
    """Catch SIGINT and SIGTERM as described above for the duration of the block."""
    _arrived.clear()
    _ending[0] = False
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, Any] = {}
    for sig, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
        if signal.getsignal(sig) in (default, signal.default_int_handler):
            previous[sig] = signal.signal(sig, _on_signal)
    old_hook = sys.unraisablehook
    swallowed = threading.Event()
    done = threading.Event()

    def repost() -> None:
        # posted from this thread, a moment later: the main thread takes it once it is out of the
        # finalizer (posted from the hook itself, it would land in the hook, inside the finalizer)
        while True:
            swallowed.wait()
            if done.is_set():
                return
            swallowed.clear()
            time.sleep(0.02)
            with _lock:
                if done.is_set() or _ending[0]:
                    return
                _thread.interrupt_main(signal.Signals(_arrived[-1]))

    watcher = threading.Thread(target=repost, name="rangedock-interrupt", daemon=True)
    watcher.start()

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _arrived:
            swallowed.set()
            return
        old_hook(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        with _lock:
            done.set()
            _ending[0] = True
        swallowed.set()
        time.sleep(0)  # a call: an interrupt posted before the lock runs here, into the handler that notes it
        sys.unraisablehook = old_hook
        for signum, handler in previous.items():
            signal.signal(signum, handler)
