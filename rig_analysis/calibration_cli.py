"""``spinrig calibrate | extrapolate | sweep | report`` (issue: calibration and extrapolation)."""

from __future__ import annotations


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
