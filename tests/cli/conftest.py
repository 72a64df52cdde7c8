"""Fixtures of the command-line tests."""

from __future__ import annotations

from typing import Any

import pytest

_COMPUTED: list[Any] = []


@pytest.fixture
def reproduce_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """``rangedock reproduce`` run in process computes its cases (a second or more of CPU) once per
    worker: the first run's real :class:`~rangedock.paper.reproduce.Reproduction` is handed to every
    later run. For the tests of where and how the command writes (its outputs, not its numbers,
    which tests/paper/test_reproduce.py and tests/cli/test_reproduce.py check on a run of their own)."""
    from rangedock.cli import reproduce as command

    real = command.reproduce

    def once(*args: Any, **kwargs: Any) -> Any:
        if not _COMPUTED:
            _COMPUTED.append(real(*args, **kwargs))
        return _COMPUTED[0]

    monkeypatch.setattr(command, "reproduce", once)
