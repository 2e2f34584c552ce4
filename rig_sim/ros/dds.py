"""The DDS guard for every process of the project that starts rclpy (no ROS import here).

DDS must not leave the machine: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` makes Fast DDS use
127.0.0.1 unicast only. Call :func:`ensure_localhost_dds` before ``rclpy.init``; child processes
inherit the environment it sets.
"""

from __future__ import annotations

import os
import sys

FALLBACK_DOMAIN_ID = "42"
"""Domain used when the caller set none (scripts/env.sh and the tests always set one)."""


def ensure_localhost_dds(environ: "os._Environ[str] | dict[str, str]" = os.environ) -> dict[str, str]:
    """Force localhost-only discovery and a non-default domain in ``environ``; return it."""
    environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    environ.pop("ROS_STATIC_PEERS", None)
    if not environ.get("ROS_DOMAIN_ID"):
        environ["ROS_DOMAIN_ID"] = FALLBACK_DOMAIN_ID
        print(f"spinrig: ROS_DOMAIN_ID not set, using {FALLBACK_DOMAIN_ID}", file=sys.stderr)
    return dict(environ)
