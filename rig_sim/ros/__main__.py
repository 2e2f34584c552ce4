"""``python -m rig_sim.ros``: ``rig_node``, the signals taken before its imports (see rig_sim.ros)."""

import sys

from rig_sim.ros import rig_node

sys.exit(rig_node())
