<!-- The analysis alone: ros2 launch rig_analysis analysis.launch.xml [ns:=/lab/rig_a] [out_dir:=out]
     [run_name:=live] [use_sim_time:=false] [exit_on_converged:=false] [attitude_topic:=rig/attitude] [attitude_type:=]
     [clock_topic:=clock]
     (docs/ros2-workspace.md; analysis.launch.py is the same).
     Records <out_dir>/<run_name>.mcap and .rrd and writes <out_dir>/<run_name>-summary.json at exit.
     Its names are relative to ns; attitude_topic remaps the measured attitude (relative to ns, or
     absolute), e.g. to a camera that publishes elsewhere; attitude_type names its message type
     (empty: the rig's own on rig/attitude, else the type its publisher announces). With use_sim_time it follows
     clock_topic: by default <ns>/clock, where a rig in ns publishes its clock (/clock at the root). The launch ends
     when the node does (exit_on_converged, or an error). -->
<launch>
  <arg name="ns" default="" description="namespace of the analysis node: that of the rig it follows, e.g. /lab/rig_a"/>
  <arg name="out_dir" default="out" description="directory of the recording (.mcap, .rrd) and the summary (-summary.json)"/>
  <arg name="run_name" default="live" description="file name stem of the recording and the summary"/>
  <arg name="use_sim_time" default="false" description="follow /clock: true when the rig runs at time_scale other than 1"/>
  <arg name="exit_on_converged" default="false" description="shut down (and end the launch) once the T_nut fit has converged"/>
  <arg name="attitude_topic" default="rig/attitude" description="measured attitude to analyse, relative to ns or absolute"/>
  <arg name="attitude_type" default="" description="its message type, e.g. geometry_msgs/msg/PoseStamped (empty: the rig's own on rig/attitude, else the type its publisher announces)"/>
  <arg name="clock_topic" default="clock" description="the clock followed with use_sim_time, relative to ns or absolute (default: the rig&apos;s in ns, /clock at the root)"/>

  <node pkg="rig_analysis" exec="analysis_node" namespace="$(var ns)" output="screen" on_exit="shutdown">
    <param name="mcap_path" value="$(var out_dir)/$(var run_name).mcap" type="str"/>
    <param name="rrd_path" value="$(var out_dir)/$(var run_name).rrd" type="str"/>
    <param name="summary_path" value="$(var out_dir)/$(var run_name)-summary.json" type="str"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <param name="exit_on_converged" value="$(var exit_on_converged)" type="bool"/>
    <param name="attitude_type" value="$(var attitude_type)" type="str"/>
    <remap from="rig/attitude" to="$(var attitude_topic)"/>
    <remap from="/clock" to="$(var clock_topic)"/>
  </node>
</launch>
