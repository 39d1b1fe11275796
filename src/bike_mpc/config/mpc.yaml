# bike_mpc configuration (bike_mpc.config.MpcConfig). Every key is optional; the values
# below are the defaults: Table III of Persson et al. plus the choices documented in
# docs/mpc.md. Angles may be written as expressions of pi ("pi/6").
mpc:
  # --- Table III ---
  Ts: 0.1                   # s, MPC sample time and ZOH step of Eq. 21
  Hp: 10                    # prediction horizon (samples)
  Hu: 4                     # control horizon; inputs held constant after it
  nominal_speed: 3.888888888888889   # m/s (14 km/h): linearisation speed, u_r = [v, 0]
  Q: [5, 10, 5, 10, 0]      # weights on y - r, y = [psi, x, y, phi, delta]
  R: [0, 0]                 # weights on u - u_r, u = [v, phi*]
  S: [0.1, 0.1]             # weights on du
  v_min_factor: 0.5         # 0.5 v <= v_cmd
  v_max_factor: 1.5         # v_cmd <= 1.5 v
  phi_ref_max: pi/6         # |phi*| <= pi/6
  du_min: [-0.2, -pi/3]     # per-sample input moves
  du_max: [0.2, pi/3]
  y_min: [-pi, -50, -50, -pi/6, -pi/3]
  y_max: [pi, 0.1, 50, pi/6, pi/3]
  # --- output bounds (docs/mpc.md, "Soft output bounds") ---
  soft_outputs: true        # slack variables with an exact L1 penalty
  output_bounds_on: error   # "error": on y_k - r_k (feasible reading of Table III);
                            # "output": on y_k as Eq. 23 is printed (x <= 0.1 m is then
                            # violated by any forward motion: the bike slows to v_min)
  slack_l1: 1000.0          # exact-penalty weight (> output-bound multipliers, ~100 seen)
  slack_l2: 1.0             # small quadratic weight on the slack
  bound_steps: 0            # output bounds on y_1..y_K only (0: all Hp; 10 = 1 s for Hp 50)
  bound_tail: drop          # beyond K: "drop" the bounds, or "l2" (soft, quadratic only)
  # --- reference extraction ---
  reference_mode: time      # "time" (paper) or "nearest" (nearest point + lookahead)
  reference_offset: 1       # time mode: index = round((t - t0)/Ts) + offset
  nearest_lookahead: 1      # nearest mode: points ahead of the nearest one
  search_window: 40         # points searched either side of the previous index
  frame_rotation: bike      # Eq. 22 rotation by psi ("eq22_literal": psi - dpsi as printed)
  goal_radius: 1.0          # m, goal reached within this distance of the final point
  goal_lateral_tol: 2.0     # m, ... or crossing its finish line within this lateral offset
  # --- failures ---
  max_failures: 3           # consecutive failures before the safe command
  fallback_speed_factor: 0.5  # safe command: lean 0 at 0.5 v
  # --- OSQP ---
  eps_abs: 1.0e-4
  eps_rel: 1.0e-4
  max_iter: 4000
  time_limit: 0.05          # s (0: none)
  polish: false
  warm_start: true
  adaptive_rho: true
  check_termination: 25
  scaling: 10
  rho: 0.1
  sigma: 1.0e-6
  alpha: 1.6
  accept_inaccurate: true   # "solved inaccurate" counts as solved
