<?xml version="1.0"?>
<!-- The graph on the bike: the CAN bridge in place of the sim plant (bike run with plant can, without
     the emulated bus), for an apt install:
       ros2 launch bike_bringup bike_can.launch.xml channel:=can0
     bringup/bike_bringup/test/test_bringup_launch.py checks it against bike_bringup.graph.node_specs (plant can) and
     bike_can_bridge.plant.bridge_argv: same nodes, parameters, remappings (none), priorities. -->
<launch>
  <arg name="track" default="short" description="built-in track name or a track file"/>
  <arg name="speed_kmh" default="14.0" description="nominal speed [km/h]"/>
  <arg name="params_file" default="$(find-pkg-share bike_model)/config/bike_params.yaml"
       description="bike parameter YAML (Table I)"/>
  <arg name="setup" default="improved"
       description="controller setup (share/bike_model/config/setup_NAME.yaml: paper, paper-literal, improved) or a setup YAML file, as bike sim / bike run --config"/>
  <arg name="output" default="run.mcap" description="the recording"/>
  <arg name="require_arm" default="true"
       description="the ride starts only at the operator's arm (bike arm; docs/safety.md)"/>
  <arg name="interface" default="socketcan" description="python-can interface"/>
  <arg name="channel" default="can0" description="python-can channel"/>

  <node pkg="bike_bag" exec="recorder">
    <param name="output" value="$(var output)"/>
  </node>
  <node pkg="bike_viz" exec="viz_node">
    <param name="params_file" value="$(var params_file)"/>
  </node>
  <node pkg="bike_sim" exec="path_publisher">
    <param name="track" value="$(var track)"/>
    <param name="speed_kmh" value="$(var speed_kmh)"/>
    <param name="setup" value="$(var setup)"/>
  </node>
  <node pkg="bike_supervisor" exec="supervisor">
    <param name="require_arm" value="$(var require_arm)"/>
    <env name="BIKE_RT_PRIORITY" value="22"/>
  </node>
  <node pkg="bike_mpc" exec="mpc_node">
    <param name="setup" value="$(var setup)"/>
    <param name="speed_kmh" value="$(var speed_kmh)"/>
    <param name="params_file" value="$(var params_file)"/>
    <!-- STANDBY until the supervisor says TRACKING (docs/safety.md) -->
    <param name="require_supervisor" value="true"/>
    <env name="BIKE_RT_PRIORITY" value="20"/>
  </node>
  <node pkg="bike_estimation" exec="estimator_node">
    <param name="setup" value="$(var setup)"/>
    <param name="params_file" value="$(var params_file)"/>
    <env name="BIKE_RT_PRIORITY" value="25"/>
  </node>
  <node pkg="bike_balance" exec="balance_node">
    <param name="setup" value="$(var setup)"/>
    <param name="state_timeout_s" value="0.1"/>
    <param name="imu_timeout_s" value="0.1"/>
    <param name="actuation_delay_s" value="0.004"/>
    <env name="BIKE_RT_PRIORITY" value="25"/>
  </node>
  <node pkg="bike_can_bridge" exec="can_bridge_node">
    <param name="autostart" value="true"/>
    <param name="interface" value="$(var interface)"/>
    <param name="channel" value="$(var channel)"/>
    <env name="BIKE_RT_PRIORITY" value="25"/>
  </node>
</launch>
