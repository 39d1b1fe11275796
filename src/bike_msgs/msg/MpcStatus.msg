# Status of one MPC cycle (10 Hz). header.stamp: cycle time; header.frame_id: "map".
std_msgs/Header header

uint8 STATUS_SOLVED = 0       # QP solved to tolerance
uint8 STATUS_FALLBACK = 1     # solver failed; previous solution shifted one step used
uint8 STATUS_SAFE_STOP = 2    # 3+ failures in a row: lean 0 at reduced speed
uint8 STATUS_GOAL = 3         # goal reached, stopping
uint8 STATUS_NO_PATH = 4      # no valid path: nothing commanded
uint8 STATUS_NO_STATE = 5     # no valid state: nothing commanded
uint8 STATUS_STANDBY = 6      # the supervisor is not in TRACKING/DEGRADED/STOPPING: nothing commanded
uint8 status
string solver_status          # solver's own status text (e.g. "solved", "maximum iterations reached")

int32 iterations              # [-] solver iterations this cycle
float64 solve_time            # [s] QP solve time
float64 cycle_time            # [s] whole step: reference extraction + update + solve
float64 cost                  # [-] QP objective value
float64 cross_track_error     # [m] signed lateral distance to the path, positive = path to the left
float64 heading_error         # [rad] path heading minus bike heading, wrapped to (-pi, pi]
float64 progress              # [m] arc length of the current reference point along the path
uint32 consecutive_failures   # [-]
uint32 rejected_states        # [-] total state messages rejected (NaN/Inf)
uint32 rejected_paths         # [-] total path messages rejected
