<?xml version="1.0"?>
<!-- The graph `bike run` starts (bike_bringup.graph.node_specs, the sim plant), for an apt install:
       ros2 launch bike_bringup bike_sim.launch.xml track:=short speed_kmh:=14.0
     bringup/bike_bringup/test/test_bringup_launch.py checks it against node_specs: same nodes, parameters, remappings
     (none) and real-time priorities (BIKE_RT_PRIORITY, applied by bike_common.run_node). -->
<launch>
  <arg name="track" default="short" description="built-in track name or a track file"/>
  <arg name="speed_kmh" default="14.0" description="nominal speed [km/h]"/>
  <arg name="seed" default="0" description="noise seed of the plant"/>
  <arg name="params_file" default="$(find-pkg-share bike_model)/config/bike_params.yaml"
       description="bike parameter YAML (Table I)"/>
  <arg name="setup" default="improved"
       description="controller setup (share/bike_model/config/setup_NAME.yaml: paper, paper-literal, improved) or a setup YAML file, as bike sim / bike run --config"/>
  <arg name="output" default="run.mcap" description="the recording"/>
  <arg name="require_arm" default="true"
       description="the ride starts only at the operator's arm (bike arm; docs/safety.md)"/>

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
    <param name="state_timeout_s" value="0.03"/>
    <param name="imu_timeout_s" value="0.1"/>
    <env name="BIKE_RT_PRIORITY" value="25"/>
  </node>
  <node pkg="bike_sim" exec="plant_node">
    <param name="track" value="$(var track)"/>
    <param name="speed_kmh" value="$(var speed_kmh)"/>
    <param name="seed" value="$(var seed)"/>
    <param name="plant_model" value="whipple"/>
    <param name="whipple_params" value="paper"/>
    <param name="tyre_model" value="adams"/>
    <param name="steer_model" value="motor"/>
    <param name="params_file" value="$(var params_file)"/>
    <env name="BIKE_RT_PRIORITY" value="30"/>
  </node>
</launch>
