"""The rig alone: ``ros2 launch rig_sim rig.launch.py [ns:=/lab/rig_a] [preset:=nominal]
[config_file:=rig.toml] [identification_file:=paper.json] [time_scale:=1.0]`` (docs/ros2-workspace.md;
rig.launch.xml is the same).

The rig's topics are relative to ``ns`` (``<ns>/rig/attitude`` ...); with time_scale other than 1
it publishes its clock on ``<ns>/clock`` (``/clock`` at the root), which the analysis then follows
with ``use_sim_time`` (analysis.launch.py remaps its ``/clock`` there).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

ARGUMENTS = {
    "ns": ("", "namespace of the rig node, e.g. /lab/rig_a (empty: the root namespace)"),
    "preset": ("nominal", "preset to start from (`spinrig presets` lists them); ignored when config_file is set"),
    "config_file": ("", "TOML configuration file (it names its own base preset); empty: use preset"),
    "identification_file": ("", "identification file (spinrig identify --out): run its identified friction; "
                                "empty: the configuration's own"),
    "time_scale": ("1.0", "sim seconds per wall second, 0.01..1000; other than 1: the rig publishes its clock "
                          "on <ns>/clock"),
}
"""Launch argument: (default, description)."""


def generate_launch_description() -> LaunchDescription:
    arg = LaunchConfiguration
    rig = Node(
        package="rig_sim",
        executable="rig_node",
        namespace=arg("ns"),
        parameters=[{
            "preset": ParameterValue(arg("preset"), value_type=str),
            "config_file": ParameterValue(arg("config_file"), value_type=str),
            "identification_file": ParameterValue(arg("identification_file"), value_type=str),
            "time_scale": ParameterValue(arg("time_scale"), value_type=float),
        }],
        output="screen",
        on_exit=Shutdown(),  # a rig that stops (or never starts: bad input) ends the launch, a pipeline too
    )
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, rig])
