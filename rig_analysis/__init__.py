"""spinrig analysis: nutation and T_nut from attitude, recordings (MCAP, Rerun), the CLI."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spinrig")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"
