"""Import matplotlib on first use, with an error that names the extra to install."""

from __future__ import annotations

from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot`` with the non-interactive Agg backend unless one is already chosen."""
    try:
        import matplotlib
    except ImportError:
        raise ImportError("plotting needs matplotlib: pip install 'rangedock[plot]'") from None
    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo") and not _interactive_session():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _interactive_session() -> bool:
    import sys

    return hasattr(sys, "ps1") or "IPython" in sys.modules


def supported_formats() -> dict[str, str]:
    """File suffixes ``Figure.savefig`` can write here (from matplotlib's canvas), with a description.

    Raises ImportError (naming the extra) without matplotlib.
    """
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise ImportError("plotting needs matplotlib: pip install 'rangedock[plot]'") from None
    return dict(FigureCanvasBase.get_supported_filetypes())


def require() -> None:
    """Raise ImportError (naming the extra) unless matplotlib can be imported."""
    supported_formats()
