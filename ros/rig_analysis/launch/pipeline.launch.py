"""The pipeline, rig and analysis in one namespace: ``ros2 launch rig_analysis pipeline.launch.py
[ns:=/lab/rig_a] [preset:=nominal] [config_file:=rig.toml] [identification_file:=paper.json]
[time_scale:=10.0] [out_dir:=out] [run_name:=<preset>] [exit_on_converged:=true]``
(docs/ros2-workspace.md; pipeline.launch.xml is the same). Like ``spinrig pipeline``: by default
the launch ends when the T_nut fit has converged.

It includes rig_sim's rig.launch.py and this package's analysis.launch.py; the analysis follows
the rig's clock, ``<ns>/clock`` (use_sim_time), whenever time_scale is not 1: two pipelines in two
namespaces keep two clocks.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {
    "ns": ("", "namespace of both nodes, e.g. /lab/rig_a (empty: the root namespace)"),
    "preset": ("nominal", "preset to start from (`spinrig presets` lists them); ignored when config_file is set"),
    "config_file": ("", "TOML configuration file (it names its own base preset); empty: use preset"),
    "identification_file": ("", "identification file (spinrig identify --out): run its identified friction; "
                                "empty: the configuration's own"),
    "time_scale": ("10.0", "sim seconds per wall second, 0.01..1000; other than 1: the rig publishes its clock "
                          "on <ns>/clock"),
    "out_dir": ("out", "directory of the recording (.mcap, .rrd) and the summary (-summary.json)"),
    "run_name": (LaunchConfiguration("preset"),
                 "file name stem of the recording and the summary (default: the preset)"),
    "exit_on_converged": ("true", "end the launch once the T_nut fit has converged"),
}
"""Launch argument: (default, description)."""


def _include(package: str, launch_file: str, arguments: dict) -> IncludeLaunchDescription:
    path = PathJoinSubstitution([FindPackageShare(package), "launch", launch_file])
    return IncludeLaunchDescription(PythonLaunchDescriptionSource(path), launch_arguments=arguments.items())


def generate_launch_description() -> LaunchDescription:
    arg = LaunchConfiguration
    rig = _include("rig_sim", "rig.launch.py", {
        "ns": arg("ns"), "preset": arg("preset"), "config_file": arg("config_file"),
        "identification_file": arg("identification_file"), "time_scale": arg("time_scale")})
    analysis = _include("rig_analysis", "analysis.launch.py", {
        "ns": arg("ns"), "out_dir": arg("out_dir"), "run_name": arg("run_name"),
        "use_sim_time": PythonExpression([arg("time_scale"), " != 1.0"]),
        "exit_on_converged": arg("exit_on_converged")})
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, analysis, rig])
