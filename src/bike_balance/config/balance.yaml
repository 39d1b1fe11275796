# Balance PID (bike_balance.pid.BalancePid.from_yaml). SI units, radians.
gains:            # Table II (Persson et al.), Eq. 13; negative in the paper's sign convention
  Kp: -82.6193
  Ki: -69.4433
  Kd: -22.4138
  N: 234.4655
limits:
  steer_rate_limit: 20.0          # rad/s, |delta_dot*| (plant saturation)
  steer_limit: 1.0471975511965976 # rad, pi/3 steer stop
  steer_margin: 0.02              # rad, protection keeps |delta| <= steer_limit - margin
options:
  Ts: 0.01                        # s, 100 Hz
  derivative: lead                # derivative-filter pole: lead (-0.5), tustin, backward, ramp_invariant, or a number
  setpoint_weight_p: 1.0          # b: P on b*phi_ref - phi
  setpoint_weight_d: 0.0          # c: D on c*phi_ref - phi (0 = derivative on measurement)
  anti_windup: conditional        # conditional | back_calculation | none
  tracking_time: null             # s, back-calculation Tt; null = sqrt(Kd/Ki)
