"""The package version (read by the build backend and written into every output)."""

__version__ = "0.2.0"
