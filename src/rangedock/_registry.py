"""The one registry style: names to what builds an estimator, a sensor model or an autopilot.

Each kind of thing a user may add has one :class:`Registry` and one public decorator over it
(:func:`rangedock.estimators.register_estimator`, :func:`rangedock.sim.sensors.register_sensor`,
:func:`rangedock.vehicle.autopilot.register_autopilot`). All three behave alike:

* a name is registered once: a second registration of it raises :class:`ParameterError`
  (two builders under one name would make a scenario file or a report mean two things);
* looking up a name that is not registered raises the kind's own error (``ParameterError``,
  ``ScenarioError``, ``LinkError``) with the message "unknown <what> 'x'; known: a, b, c";
* the registry is a read-only mapping in registration order (``list(registry)`` lists the
  names; ``name in registry``, ``registry[name]`` as for a dict);
* ``with registry.restored():`` undoes on exit what was registered inside (for tests).

Entries shipped in modules that import the registry's own module (the autopilots) are named
in ``modules``: they are imported on the first read, and one missing from the installation is
skipped.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Generic, TypeVar, overload

from .errors import ParameterError

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Mapping[str, T], Generic[T]):
    """Names to builders (classes or functions) of one kind, in registration order.

    Parameters
    ----------
    what : str
        What a name names, for messages ("estimator", "range model kind", "autopilot").
    unknown : type of Exception
        Raised by :meth:`lookup` for a name that is not registered.
    hint : str
        Appended to that message (how to add one, say).
    modules : sequence of str
        Modules holding shipped entries that register themselves on import; imported on the
        first read (a module missing from the installation is skipped).
    """

    def __init__(
        self,
        what: str,
        *,
        unknown: type[Exception] = ParameterError,
        hint: str = "",
        modules: Sequence[str] = (),
    ) -> None:
        self.what = what
        self._unknown = unknown
        self._hint = hint
        self._modules = tuple(modules)
        self._loaded = not self._modules
        self._entries: dict[str, T] = {}

    @overload
    def register(self, name: str) -> Callable[[T], T]: ...
    @overload
    def register(self, name: str, item: T) -> T: ...

    def register(self, name: str, item: T | None = None) -> T | Callable[[T], T]:
        """Register ``item`` as ``name`` and return it; without ``item``, a decorator that does.

        Raises
        ------
        ParameterError
            When ``name`` is not a non-empty string, or is registered already.
        """
        if not isinstance(name, str) or not name or name != name.strip():
            raise ParameterError(f"a {self.what} name must be a non-empty string without surrounding spaces, "
                                 f"got {name!r}")

        def add(entry: T) -> T:
            if name in self._entries:
                raise ParameterError(
                    f"{self.what} {name!r} is registered already (as {_label(self._entries[name])}); "
                    f"register {_label(entry)} under another name"
                )
            self._entries[name] = entry
            return entry

        return add if item is None else add(item)

    def lookup(self, name: object) -> T:
        """What ``name`` was registered with; the kind's error, listing the names, if it was not."""
        self._load()
        if isinstance(name, str) and name in self._entries:
            return self._entries[name]
        raise self._unknown(f"unknown {self.what} {name!r}; known: {', '.join(self._entries)}{self._hint}")

    @contextmanager
    def restored(self) -> Iterator[None]:
        """Undo on exit what is registered inside (a test's own entries; the shipped ones stay)."""
        self._load()
        saved = dict(self._entries)
        try:
            yield
        finally:
            self._entries = saved

    def names(self) -> list[str]:
        """The registered names, in registration order."""
        self._load()
        return list(self._entries)

    def __getitem__(self, name: str) -> T:
        self._load()
        return self._entries[name]

    def __iter__(self) -> Iterator[str]:
        self._load()
        return iter(list(self._entries))

    def __len__(self) -> int:
        self._load()
        return len(self._entries)

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._entries

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._entries)})"

    def _load(self) -> None:
        if self._loaded:
            return
        self._loaded = True  # first: the modules register themselves while they are imported
        try:
            for module in self._modules:
                try:
                    importlib.import_module(module)
                except ModuleNotFoundError as exc:
                    if exc.name != module:
                        raise
        except BaseException:
            self._loaded = False  # a module that fails to import fails every read, not only the first
            raise


def _label(entry: object) -> str:
    return getattr(entry, "__qualname__", None) or type(entry).__name__
