"""``python -m rig_sim.ros``: ``rig_node``, the signals taken before its imports (see rig_sim.ros)."""

from rig_sim.ros import rig_node

rig_node()
