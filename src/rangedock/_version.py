"""The package version (one definition; ``rangedock.__version__`` re-exports it)."""

__version__ = "0.1.0"
