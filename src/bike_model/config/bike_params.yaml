# Table I of Persson et al. (SI units, head angle in degrees) and plant extras.
a: 0.473
h: 0.515
g: 9.82
b: 1.080
m: 23.72
c: 0.087
head_angle_deg: 72.95
steer_limit_rad: 1.0471975511965976
steer_rate_limit_rad_s: 20.0
drive_tau_s: 0.5
max_accel_m_s2: 1.5
fall_angle_rad: 0.7853981633974483
