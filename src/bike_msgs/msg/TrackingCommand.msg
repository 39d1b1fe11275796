# Outer-loop command from the MPC path tracker to the balance controller and the drive.
# header.stamp: time the command was computed; header.frame_id: "base_link".
std_msgs/Header header

uint8 MODE_TRACKING = 0   # normal MPC output
uint8 MODE_FALLBACK = 1   # solver failed: previous solution shifted, or lean 0 at reduced speed
uint8 MODE_STOP = 2       # goal reached: ride upright and stop
uint8 mode

float64 lean_setpoint     # [rad] desired lean angle phi* (paper sign convention)
float64 speed             # [m/s] desired forward speed v
builtin_interfaces/Time state_stamp   # stamp of the /bike/state the command was computed from
