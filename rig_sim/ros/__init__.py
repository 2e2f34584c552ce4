"""The rig on ROS 2: ``rig_node`` (:mod:`rig_sim.ros.node`) and its own settings
(:mod:`rig_sim.ros.settings`); the wire contract, parameters, DDS settings and signal handling it
shares with the analysis node are :mod:`rig_ros`'s.

:func:`rig_node` is the console script (and ``python -m rig_sim.ros``): it takes SIGINT, SIGTERM
and SIGHUP (:mod:`rig_ros.process`) before it imports the node, so a signal at any moment
of start-up ends the node cleanly (but for the interpreter's own first ~0.1 s,
before this code runs: see docs/nodes-and-topics.md, Stopping); ``python -m rig_sim.ros.node`` takes them only once its
imports (rclpy, NumPy, the model: a few seconds on a loaded machine) are done.
"""

from __future__ import annotations

from typing import NoReturn


def rig_node() -> NoReturn:
    """Console script ``rig_node``: ends the process with main's exit code (``exit_now``)."""
    from rig_ros.process import Shutdown, exit_now

    shutdown = Shutdown.install()
    from rig_sim.ros.node import main

    exit_now(main(shutdown=shutdown))
