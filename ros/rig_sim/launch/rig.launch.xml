<!-- The rig alone: ros2 launch rig_sim rig.launch.xml [ns:=/lab/rig_a] [preset:=nominal]
     [config_file:=rig.toml] [identification_file:=paper.json] [time_scale:=1.0]
     (docs/ros2-workspace.md; rig.launch.py is the same).
     The rig's topics are relative to ns (<ns>/rig/attitude ...); with time_scale other than 1 it
     publishes its clock on <ns>/clock (/clock at the root), which the analysis then follows with
     use_sim_time (analysis.launch remaps its /clock there). -->
<launch>
  <arg name="ns" default="" description="namespace of the rig node, e.g. /lab/rig_a (empty: the root namespace)"/>
  <arg name="preset" default="nominal" description="preset to start from (`spinrig presets` lists them); ignored when config_file is set"/>
  <arg name="config_file" default="" description="TOML configuration file (it names its own base preset); empty: use preset"/>
  <arg name="identification_file" default="" description="identification file (spinrig identify --out): run its identified friction; empty: the configuration&apos;s own"/>
  <arg name="time_scale" default="1.0" description="sim seconds per wall second, 0.01..1000; other than 1: the rig publishes its clock on &lt;ns&gt;/clock"/>

  <node pkg="rig_sim" exec="rig_node" namespace="$(var ns)" output="screen" on_exit="shutdown">
    <param name="preset" value="$(var preset)" type="str"/>
    <param name="config_file" value="$(var config_file)" type="str"/>
    <param name="identification_file" value="$(var identification_file)" type="str"/>
    <param name="time_scale" value="$(var time_scale)" type="float"/>
  </node>
</launch>
