"""The analysis alone: ``ros2 launch rig_analysis analysis.launch.py [ns:=/lab/rig_a]
[out_dir:=out] [run_name:=live] [use_sim_time:=false] [exit_on_converged:=false]
[attitude_topic:=rig/attitude] [attitude_type:=] [clock_topic:=clock]`` (docs/ros2-workspace.md;
analysis.launch.xml is the same).

Records ``<out_dir>/<run_name>.mcap`` and ``.rrd`` and writes ``<out_dir>/<run_name>-summary.json``
at exit. Its names are relative to ``ns``; ``attitude_topic`` remaps the measured attitude
(relative to ``ns``, or absolute), e.g. to a camera that publishes elsewhere; ``attitude_type``
names its message type (empty: the rig's own on rig/attitude, else the type its publisher
announces). With ``use_sim_time`` it follows ``clock_topic``: by default ``<ns>/clock``, where a
rig in ``ns`` publishes its clock (``/clock`` at the root). The launch ends when the node does
(``exit_on_converged``, or an error).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

ARGUMENTS = {
    "ns": ("", "namespace of the analysis node: that of the rig it follows, e.g. /lab/rig_a"),
    "out_dir": ("out", "directory of the recording (.mcap, .rrd) and the summary (-summary.json)"),
    "run_name": ("live", "file name stem of the recording and the summary"),
    "use_sim_time": ("false", "follow /clock: true when the rig runs at time_scale other than 1"),
    "exit_on_converged": ("false", "shut down (and end the launch) once the T_nut fit has converged"),
    "attitude_topic": ("rig/attitude", "measured attitude to analyse, relative to ns or absolute"),
    "attitude_type": ("", "its message type, e.g. geometry_msgs/msg/PoseStamped (empty: the rig's own on "
                          "rig/attitude, else the type its publisher announces)"),
    "clock_topic": ("clock", "the clock followed with use_sim_time, relative to ns or absolute (default: the "
                             "rig's in ns, /clock at the root)"),
}
"""Launch argument: (default, description)."""


def generate_launch_description() -> LaunchDescription:
    arg = LaunchConfiguration

    def output(suffix: str) -> list:
        """<out_dir>/<run_name><suffix>"""
        return [PathJoinSubstitution([arg("out_dir"), arg("run_name")]), suffix]

    analysis = Node(
        package="rig_analysis",
        executable="analysis_node",
        namespace=arg("ns"),
        parameters=[{
            "mcap_path": ParameterValue(output(".mcap"), value_type=str),
            "rrd_path": ParameterValue(output(".rrd"), value_type=str),
            "summary_path": ParameterValue(output("-summary.json"), value_type=str),
            "use_sim_time": ParameterValue(arg("use_sim_time"), value_type=bool),
            "exit_on_converged": ParameterValue(arg("exit_on_converged"), value_type=bool),
            "attitude_type": ParameterValue(arg("attitude_type"), value_type=str),
        }],
        remappings=[("rig/attitude", arg("attitude_topic")), ("/clock", arg("clock_topic"))],
        output="screen",
        on_exit=Shutdown(),
    )
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, (default, text) in ARGUMENTS.items()]
    return LaunchDescription([*declared, analysis])
