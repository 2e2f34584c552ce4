"""``spinrig replay | play`` (issue: analysis node, recordings and replay)."""

from __future__ import annotations


def register(add) -> None:
    """Add this module's subcommands with ``add(name, func, help) -> ArgumentParser``."""
