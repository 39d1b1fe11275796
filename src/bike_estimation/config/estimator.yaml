# bike_estimation: extended Kalman filter configuration (EstimatorConfig; docs/estimation.md).
# Sigmas are measurement-noise standard deviations, q_* are continuous process-noise PSDs.
# Values match the bike_model.sensors.SensorSuite defaults with a margin.
# A ROS parameter file may wrap this mapping as  estimator_node: {ros__parameters: {...}}.

datum: [59.4798, 17.8286, 0.0]      # map origin (lat deg, lon deg, alt m); GNSS -> ENU about it
history_window_s: 0.5               # late messages up to this age are fused by a re-run
max_step_s: 0.01                    # longest prediction sub-step

# measurement noise (sigma)
gyro_sigma: 0.003                   # rad/s     (suite: 0.002 white)
accel_sigma: 0.03                   # m/s^2     (suite: 0.02 white)
accel_x_unknown_vdot_sigma: 1.0     # m/s^2 extra on accel x while no speed command is known
steer_sigma: 0.0006                 # rad       (4096-count encoder: q/sqrt(12) = 0.00044)
wheel_sigma: 0.035                  # m/s       (2048-count encoder at 100 Hz: q/sqrt(12) = 0.031)
gnss_sigma_m: 0.5                   # m, used when a fix has no covariance
gnss_min_sigma_m: 0.005             # m, added in quadrature to a message covariance

# process noise (PSD)
steer_disturbance_psd: 0.004914     # (rad/s)^2 s: Sec. V-A, 0.701^2 held 10 ms
q_steer_rate_free: 400.0            # (rad/s^2)^2 s: steer-rate random walk without commands
q_phi_ddot: 0.01                    # (rad/s^2)^2 s: lean-acceleration model error
q_psi: 1.0e-6                       # rad^2/s
q_v: 0.05                           # (m/s^2)^2 s
q_pos: 1.0e-4                       # m^2/s
q_bias: 1.0e-8                      # (rad/s)^2/s gyro bias random walk

initial_sigma: {x: 1000.0, y: 1000.0, psi: 3.1416, v: 1.0, phi: 0.1, phi_dot: 0.2,
                delta: 0.05, delta_dot: 0.5, gyro_bias_x: 0.01, gyro_bias_z: 0.01}

# innovation gate: chi-square probability per sensor (threshold chi2.ppf(p, dim))
gate_probability: {imu: 0.99999, steer: 0.99999, wheel: 0.99999, gnss: 0.9999}
gate_max_consecutive: 20            # then fuse anyway (no self lock-out)

imu_position: [0.0, 0.0]            # (forward, up) in base_link, m
gnss_antenna_position: [0.0, 0.0]   # (forward, up) in base_link, m
lean_sign: -1.0                     # IMU roll about body x = lean_sign * phi (bike_model: -1)
motor_pole: 100.0                   # Eq. 11
heading_bootstrap: true
heading_bootstrap_sigma: 0.5
heading_bootstrap_distance_m: 2.0
roll_model: pointmass               # lean dynamics: pointmass (Eq. 7) or whipple (multibody bicycle)
roll_whipple_params: paper          # Whipple parameter set of roll_model whipple
