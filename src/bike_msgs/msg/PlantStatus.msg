# Status of the plant (sim plant node or CAN bridge). header.stamp: plant time.
std_msgs/Header header

bool fallen                   # |phi| passed the fall angle; the plant stopped
bool held                     # the launcher still holds the bike (bridge: no enabled steer command sent yet)
float64 sim_time              # [s] plant time since start (bridge: since streaming started)
float64 distance              # [m] distance travelled
float64 actuation_latency     # [s] last sensor stamp -> steer command answering it
uint32 commands_received      # [-]
uint32 commands_rejected      # [-] NaN/Inf or out-of-envelope commands
uint32 commands_refused       # [-] of those, the NaN/Inf ones (dropped, not clamped)
bool lockstep_held             # lockstep: the plant holds at a fault's tick until ~/lockstep_resume
# the tyres (sim plant with the Whipple bicycle): peak lateral friction use |F_lat| / (mu N) of
# each wheel since the previous status; NaN where the plant has no tyre model (the point mass,
# the CAN bridge: the real bike measures no tyre forces)
float64 friction_use_rear     # [-]
float64 friction_use_front    # [-]
string fall_reason            # "" (not fallen), "lean", "slide-out", ... (bike_model.plants); "" on the CAN bridge
