"""signalsight: traffic-camera images to traffic-signal timings."""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:  # one place for the version: pyproject.toml, read back from the installed metadata
    __version__ = _version("signalsight")
except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
    __version__ = "0+unknown"
__all__ = ["__version__"]
