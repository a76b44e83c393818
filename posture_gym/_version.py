"""The package's version, in one place (the checkpoints record it)."""

__version__ = "0.2.0"
