"""colcon build of the ROS package rig_sim from the repository's source (see ros/ament_setup.py)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ament_setup import setup_package

setup_package()
