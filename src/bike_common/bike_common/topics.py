"""Topic names, frames and sensor-message conventions of the graph (the contract; no rclpy).

Every node takes its topic names from here so that the sim plant and the CAN bridge publish
exactly the same messages. See docs/interfaces.md for the conventions in prose.
"""

IMU = "/bike/imu"                      # sensor_msgs/Imu, >= 100 Hz, SENSOR_QOS
JOINT_STATES = "/bike/joint_states"    # sensor_msgs/JointState, 100 Hz, SENSOR_QOS
GNSS = "/bike/gnss"                    # sensor_msgs/NavSatFix, 10 Hz, SENSOR_QOS
STATE = "/bike/state"                  # bike_msgs/BikeState, 100 Hz, CONTROL_QOS
REFERENCE_PATH = "/bike/reference_path"  # nav_msgs/Path, LATCHED_QOS
TRACKING_CMD = "/bike/tracking_cmd"    # bike_msgs/TrackingCommand, 10 Hz, CONTROL_QOS
STEER_RATE_CMD = "/bike/cmd/steer_rate"  # bike_msgs/SteerRateCommand, 100 Hz, CONTROL_QOS
MPC_STATUS = "/bike/mpc/status"        # bike_msgs/MpcStatus, 10 Hz
MPC_PREDICTION = "/bike/mpc/prediction"  # nav_msgs/Path, 10 Hz
BALANCE_STATUS = "/bike/balance/status"  # bike_msgs/BalanceStatus, 100 Hz
PLANT_STATUS = "/bike/plant/status"    # bike_msgs/PlantStatus, 10 Hz (sim plant, CAN bridge)
SUPERVISOR_STATUS = "/bike/supervisor/status"  # bike_msgs/SupervisorStatus, 20 Hz
GROUND_TRUTH = "/sim/ground_truth"     # bike_msgs/BikeState, 100 Hz (sim plant only)
DIAGNOSTICS = "/diagnostics"           # diagnostic_msgs/DiagnosticArray, 1 Hz
CLOCK = "/clock"                       # rosgraph_msgs/Clock (sim time)
#: lockstep: the nodes no tick waits for any more (std_msgs/String, comma-separated names,
#: latched; the lockstep plant publishes it when it resumes after a fault's hold)
LOCKSTEP_DROPPED = "/bike/lockstep/dropped"
TF = "/tf"                             # tf2_msgs/TFMessage: odom -> base_link, joints (viz_node)
TF_STATIC = "/tf_static"               # tf2_msgs/TFMessage, latched: map -> odom, fixed joints
ODOM = "/bike/odom"                    # nav_msgs/Odometry: the estimate, with covariance
GROUND_TRUTH_ODOM = "/sim/ground_truth/odom"  # nav_msgs/Odometry: the sim plant's truth
ROBOT_DESCRIPTION = "/robot_description"  # std_msgs/String (URDF), transient local
MARKERS = "/bike/markers"              # visualization_msgs/MarkerArray (viz_node)

MAP_FRAME = "map"                      # ENU, origin at the track datum
BASE_FRAME = "base_link"               # rear-wheel contact point, x forward, z up
IMU_FRAME = "imu_link"                 # rigidly on the rear frame: base_link leaned by phi
GNSS_FRAME = "gnss_link"               # the GNSS antenna, rigidly on the rear frame
ODOM_FRAME = "odom"                    # REP 105; map -> odom is the identity (bike_common.frames)

#: JointState names and units: steer position [rad] and velocity [rad/s] (delta, delta_dot);
#: rear_wheel position [rad] (wrapped to [-pi, pi)) and velocity [rad/s] = v / WHEEL_RADIUS_M.
JOINT_STEER = "steer"
JOINT_REAR_WHEEL = "rear_wheel"
#: Rear wheel rolling radius [m] used to convert the wheel's angular rate to speed (parameter
#: ``wheel_radius`` of the plant, bridge and estimator; this is the default).
WHEEL_RADIUS_M = 0.35

#: Default GNSS datum (latitude, longitude [deg], altitude [m]) of the local ENU "map" frame:
#: the go-kart track of the paper (OpenStreetMap link in its footnote 3).
DEFAULT_DATUM = (59.47979, 17.82856, 0.0)
