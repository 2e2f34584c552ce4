"""``python -m rig_analysis.ros``: ``analysis_node``, the signals taken before its imports (see
rig_analysis.ros)."""

from rig_analysis.ros import analysis_node

analysis_node()
