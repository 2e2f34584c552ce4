"""The analysis on ROS 2: ``analysis_node`` (:mod:`rig_analysis.ros.node`), ``spinrig play`` and
``spinrig pipeline``.

:func:`analysis_node` is the console script (and ``python -m rig_analysis.ros``): it takes
SIGINT, SIGTERM and SIGHUP (:mod:`rig_ros.process`) before it imports the node, so a signal
at any moment of start-up ends the node cleanly (but for the interpreter's own first ~0.1 s,
before this code runs: see docs/nodes-and-topics.md, Stopping); ``python -m rig_analysis.ros.node`` takes them
only once its imports (rclpy, SciPy, Rerun: a few seconds on a loaded machine) are done.
"""

from __future__ import annotations

from typing import NoReturn


def analysis_node() -> NoReturn:
    """Console script ``analysis_node``: ends the process with main's exit code (``exit_now``)."""
    from rig_ros.process import Shutdown, exit_now

    shutdown = Shutdown.install()
    from rig_analysis.ros.node import main

    exit_now(main(shutdown=shutdown))
