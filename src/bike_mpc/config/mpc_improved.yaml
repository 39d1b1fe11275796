# bike_mpc core configuration "improved" (docs/improvements.md): everything else as mpc.yaml.
# The graph (`bike run`) uses it by default: with the estimator and the DDS hops in the loop
# the inner loop is slower still, and Eq. 17's model (derivative on the error) drives the
# paper's MPC into a lean-setpoint limit cycle already at 14 km/h.
mpc:
  pid_model: measured_derivative   # the balance PID as bike_balance runs it (D on the lean)
  pid_setpoint_weight_p: 1.0       # = balance_node setpoint_weight_p
  pid_setpoint_weight_d: 0.0       # = balance_node setpoint_weight_d
  Q: [10, 40, 20, 10, 0]           # weights on [psi, x, y, phi, delta]
  # the lean setpoint moves at most 0.08 rad per 0.1 s step (Table III: pi/3): with the
  # balance PID's setpoint slew (0.8 rad/s) it keeps the steer accelerations the tyres carry
  # (mpc_node: its dphi_ref_max parameter sets this bound; bike run passes 0.08)
  du_min: [-0.2, -0.08]            # [m/s, rad] per step
  du_max: [0.2, 0.08]
  # the roll in the prediction model: the Whipple bicycle (paper set) linearised at the
  # nominal speed, the steer's acceleration reacting on the roll (docs/improvements.md)
  roll_model: whipple
  roll_whipple_params: paper
