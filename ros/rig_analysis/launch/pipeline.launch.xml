<!-- The pipeline, rig and analysis in one namespace: ros2 launch rig_analysis pipeline.launch.xml
     [ns:=/lab/rig_a] [preset:=nominal] [config_file:=rig.toml] [identification_file:=paper.json]
     [time_scale:=10.0] [out_dir:=out] [run_name:=<preset>] [exit_on_converged:=true]
     (docs/ros2-workspace.md; pipeline.launch.py is the same). Like `spinrig pipeline`: by default
     the launch ends when the T_nut fit has converged.
     It includes rig_sim's rig.launch.xml and this package's analysis.launch.xml; the analysis
     follows the rig's clock, <ns>/clock (use_sim_time), whenever time_scale is not 1: two pipelines
     in two namespaces keep two clocks. -->
<launch>
  <arg name="ns" default="" description="namespace of both nodes, e.g. /lab/rig_a (empty: the root namespace)"/>
  <arg name="preset" default="nominal" description="preset to start from (`spinrig presets` lists them); ignored when config_file is set"/>
  <arg name="config_file" default="" description="TOML configuration file (it names its own base preset); empty: use preset"/>
  <arg name="identification_file" default="" description="identification file (spinrig identify --out): run its identified friction; empty: the configuration&apos;s own"/>
  <arg name="time_scale" default="10.0" description="sim seconds per wall second, 0.01..1000; other than 1: the rig publishes its clock on &lt;ns&gt;/clock"/>
  <arg name="out_dir" default="out" description="directory of the recording (.mcap, .rrd) and the summary (-summary.json)"/>
  <arg name="run_name" default="$(var preset)" description="file name stem of the recording and the summary (default: the preset)"/>
  <arg name="exit_on_converged" default="true" description="end the launch once the T_nut fit has converged"/>

  <include file="$(find-pkg-share rig_analysis)/launch/analysis.launch.xml">
    <arg name="ns" value="$(var ns)"/>
    <arg name="out_dir" value="$(var out_dir)"/>
    <arg name="run_name" value="$(var run_name)"/>
    <arg name="use_sim_time" value="$(eval '$(var time_scale) != 1.0')"/>
    <arg name="exit_on_converged" value="$(var exit_on_converged)"/>
  </include>
  <include file="$(find-pkg-share rig_sim)/launch/rig.launch.xml">
    <arg name="ns" value="$(var ns)"/>
    <arg name="preset" value="$(var preset)"/>
    <arg name="config_file" value="$(var config_file)"/>
    <arg name="identification_file" value="$(var identification_file)"/>
    <arg name="time_scale" value="$(var time_scale)"/>
  </include>
</launch>
