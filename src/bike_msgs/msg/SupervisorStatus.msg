# Status of the safety supervisor (20 Hz). header.stamp: publish time (node clock);
# header.frame_id: "base_link". The limits are the command gate (docs/safety.md): the drive's
# speed is min(speed command, speed_limit) and |lean setpoint| <= lean_setpoint_limit at the
# balance controller, the sim plant and the CAN bridge. A consumer that has seen this topic and
# misses it for 200 ms acts as STOPPING on its own.
std_msgs/Header header

uint8 MODE_STARTUP = 0    # inputs not yet healthy or estimate not converged: MPC does not act
uint8 MODE_TRACKING = 1   # everything healthy: the MPC tracks the path
uint8 MODE_DEGRADED = 2   # GNSS, MPC or estimator degraded: ride upright(ish) and slow down
uint8 MODE_STOPPING = 3   # controlled deceleration while balancing
uint8 MODE_STOPPED = 4    # drive off (speed 0), lean setpoint 0
uint8 MODE_ESTOP = 5      # latched; released only by an explicit operator action
uint8 mode
string mode_name          # STARTUP, TRACKING, ...
string[] reasons          # why the supervisor is not TRACKING (empty in TRACKING)

float64 speed_limit           # [m/s] gate on the drive speed (inf: no limit)
float64 lean_setpoint_limit   # [rad] gate on |lean setpoint|
float64 time_in_mode          # [s] since the mode was entered (monotonic clock)
uint32 transitions            # [-] mode changes since start
uint32 degraded_entries       # [-] entries into DEGRADED
uint32 inputs_stale           # [-] input-freshness violations seen (counted per onset)
uint32 rejected_inputs        # [-] input messages rejected (NaN/Inf, out of range)
uint32 session                # [-] this supervisor's, drawn at its start: consumers follow one
uint32 arm_seq                # [-] operator arms so far (~/arm): a stop latches until a newer one
