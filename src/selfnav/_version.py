"""The installed package's version, read from its metadata (pyproject.toml is the one source)."""

from importlib import metadata

try:
    __version__ = metadata.version("selfnav")
except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare source tree
    __version__ = "0+unknown"
