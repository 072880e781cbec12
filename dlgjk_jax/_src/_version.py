"""The package version, at the bottom of the import graph (every layer may read it)."""

__version__ = "0.1.0"
