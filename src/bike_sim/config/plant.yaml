# Defaults of plant_node (override with --ros-args -p name:=value or --params-file).
plant_node:
  ros__parameters:
    track: short
    speed_kmh: 14.0
    seed: 0
    disturbance: true
    imu_rate_hz: 100.0
    gnss_rate_hz: 10.0
    gnss_sigma_m: 0.02
    min_hold_s: 1.0
    initial_lean_deg: 0.0
    sim_time: false
    imu_first: true
    real_time_factor: 1.0
