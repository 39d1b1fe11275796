# Defaults of estimator_node (ROS parameter file; override with --ros-args -p name:=value or
# --params-file). Noise and gate values equal EstimatorConfig / config/estimator.yaml; see
# docs/estimation.md ("Node") for what each one does.
estimator_node:
  ros__parameters:
    params_file: ""                    # bike parameter YAML (empty: Table I)
    datum_lat: 59.47979                # = bike_common.topics.DEFAULT_DATUM (same as the plant)
    datum_lon: 17.82856
    datum_alt: 0.0
    wheel_radius: 0.35                 # m, rear_wheel velocity [rad/s] * radius = speed
    # measurement noise (sigma)
    gyro_sigma: 0.003
    accel_sigma: 0.03
    accel_x_unknown_vdot_sigma: 1.0
    steer_sigma: 0.0006
    wheel_sigma: 0.035
    gnss_sigma_m: 0.5
    gnss_min_sigma_m: 0.005
    # process noise (PSD)
    steer_disturbance_psd: 0.004914
    q_steer_rate_free: 400.0
    q_phi_ddot: 0.01
    q_psi: 1.0e-6
    q_v: 0.05
    q_pos: 1.0e-4
    q_bias: 1.0e-8
    # gating and late messages
    gate_probability_imu: 0.99999
    gate_probability_steer: 0.99999
    gate_probability_wheel: 0.99999
    gate_probability_gnss: 0.9999
    # After this many consecutive gate rejections of one sensor the next one is fused anyway.
    # 2 (not the core's 20): with the DDS hops in the loop the steering can move faster than
    # the process model predicts (commands reach the motor ~5 ms after the stamp they answer);
    # 20 rejections = 200 ms with the steer estimate stuck while the bike steered 15 deg, and
    # the balance loop fell (measured in bike run, docs/estimation.md). Outliers such as a
    # 20 m GNSS jump are single samples and are still rejected.
    gate_max_consecutive: 2
    history_window_s: 0.5
    max_future_s: 0.5
    restart_after: 50
    # initialisation: heading from initial_heading (NaN = not given), else the heading of the
    # reference-path pose nearest the fix (if within path_start_radius_m), else GNSS motion
    initial_heading: .nan
    initial_heading_sigma: 0.05
    heading_init_sigma: 0.035          # rad: GNSS-motion heading good enough to go valid
    use_reference_path: true
    path_start_radius_m: 3.0
    use_commands: true
    delta_dot_from_joint: false
    # output
    max_speed: 25.0          # m/s: a faster estimate is implausible -> re-initialise
    imu_timeout_s: 0.05
    max_predict_s: 0.5
    watchdog_rate_hz: 100.0
    diagnostics_period_s: 1.0
