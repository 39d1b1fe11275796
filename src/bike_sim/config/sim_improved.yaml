# bike sim / bike experiment: our design (docs/improvements.md has each change and its
# measured effect). Same plant, noise, PID gains and Table III bounds as `paper`.
name: improved
description: "MPC model of the PID as implemented and of the Whipple roll; bounded lean-setpoint rate; friction-aware speed"
mpc:
  # 1. prediction model: the balance PID as bike_balance runs it (P on phi* - phi, D on the
  #    measured lean only, I on e) instead of Eq. 17's derivative on the error. Eq. 17 predicts
  #    a lean step response 2-3x faster than the real loop (derivative kick), which drove the
  #    paper's MPC into a +-30 deg lean-setpoint limit cycle at >= 16 km/h.
  pid_model: measured_derivative
  pid_setpoint_weight_p: 1.0     # must equal the balance PID's setpoint_weight_p (b)
  pid_setpoint_weight_d: 0.0     # ... and setpoint_weight_d (c)
  # 2. weights on [psi, x, y, phi, delta]: position x4, heading x2 (lean 10 as Table III)
  Q: [10, 40, 20, 10, 0]
  # 5. the roll in the prediction model: the Carvallo-Whipple bicycle (paper set) linearised
  #    at the nominal speed and driven through the steer motor, where the steer's
  #    acceleration reacts on the roll (the point mass's Eq. 9 has no such term)
  roll_model: whipple
  roll_whipple_params: paper
  # 3. the lean setpoint moves at most 0.08 rad per 0.1 s step (Table III: pi/3 = 1.05 rad),
  #    and the balance PID ramps it at 0.8 rad/s: a setpoint jump kicks the P term, a fast
  #    steer, and on a bicycle with tyres (the Whipple plant) the steer's acceleration needs
  #    more lateral force than the front tyre has
  du_min: [-0.2, -0.08]
  du_max: [0.2, 0.08]
balance:             # Table II gains (docs/balance.md)
  options:
    # 4. D on the measured lean rate (the gyro's roll rate through the estimate), not on the
    #    difference of the measured lean: the paper's lean noise through the lead pole made
    #    +-2-4 rad/s steer-rate chatter each tick, which slides the Whipple plant's front tyre
    derivative_input: lean_rate
    setpoint_slew: 0.8           # rad/s
# 6. friction-aware speed: the reference speed through a curve of radius R is at most
#    sqrt(g R tan(16 deg)) (a steady lateral demand of 0.29 g, 41 % of the tyres' mu 0.7,
#    leaving the rest to the curve entry's and the lean reversal's transients), reached by
#    braking at 2.0 m/s^2 before the curve and accelerating at 0.8 m/s^2 after it
speed_profile:
  enabled: true
  lean_max_deg: 16
  decel: 2.0
  accel: 0.8
disturbance_std: 0.701
lean_noise_std_deg: 0.0316227766
