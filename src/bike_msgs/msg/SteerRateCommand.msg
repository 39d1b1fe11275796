# Inner-loop command from the balance PID to the steering motor (plant or CAN bridge).
# header.stamp: time the command was published; header.frame_id: "base_link".
std_msgs/Header header

float64 steer_rate        # [rad/s] desired steering rate (delta_dot*), after all limits
bool enable               # false: the actuator must hold zero steering rate (safe stop)
builtin_interfaces/Time state_stamp   # stamp of the /bike/state this command answers (latency tracing)
