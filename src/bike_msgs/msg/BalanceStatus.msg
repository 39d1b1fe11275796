# Status of the balance PID (100 Hz). header.stamp: cycle time; header.frame_id: "base_link".
std_msgs/Header header

uint8 STATE_OK = 0            # fresh state, controlling
uint8 STATE_NO_TRACKING = 1   # tracking command stale: lean setpoint ramps to zero
uint8 STATE_ERROR = 2         # state and IMU stale or invalid past the timeouts: zero steer rate
uint8 STATE_FALLBACK = 3      # state stale or invalid: balancing on the IMU's lean, setpoint ramps to 0
uint8 state

float64 lean_setpoint         # [rad] setpoint used this cycle (after ramp)
float64 lean_measured         # [rad]
float64 error                 # [rad] lean_setpoint - lean_measured
float64 p_term                # [rad/s] proportional contribution
float64 i_term                # [rad/s] integral contribution
float64 d_term                # [rad/s] filtered-derivative contribution
float64 steer_rate_unlimited  # [rad/s] PID output before limits
float64 steer_rate            # [rad/s] command sent
bool rate_saturated           # steer-rate limit active
bool angle_protection         # steer-angle protection active
bool windup_hold              # anti-windup holding the integrator

float64 loop_period           # [s] measured period since the previous cycle
float64 compute_time          # [s] time spent in this cycle
uint32 rejected_nan           # [-] total state messages with NaN/Inf
uint32 rejected_stale         # [-] total cycles where the state was older than the limit
uint32 stale_tracking         # [-] total cycles with a stale tracking command
