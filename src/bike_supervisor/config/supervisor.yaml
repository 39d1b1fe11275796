# Defaults of the supervisor (override with --ros-args -p name:=value or --params-file).
# SI units, radians; ranges are in the parameter descriptors (bike_supervisor/supervisor_node.py)
# and the transition table in docs/safety.md.
supervisor:
  ros__parameters:
    rate_hz: 20.0
    state_timeout_s: 0.5
    imu_timeout_s: 0.5
    gnss_timeout_s: 0.5
    mpc_timeout_s: 0.5
    degraded_max_s: 15.0
    decel_stopping: 1.0
    operator_release: false
