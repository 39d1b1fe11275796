# mpc_node parameters (ROS 2 parameter file). Defaults of the node; command-line overrides
# (-p name:=value) win. Table III values; write the weights as floats (5.0, not 5).
# The MPC core settings that are not parameters (slack penalties, OSQP settings, reference
# offset, ...) come from mpc.yaml (or the file given in mpc_config). See docs/mpc.md, "Node".
mpc_node:
  ros__parameters:
    speed_kmh: 14.0               # nominal speed [km/h]: Eq. 21 linearisation, u_r, bounds
    Hp: 10                        # prediction horizon [samples]
    Hu: 4                         # control horizon [samples], <= Hp
    q_weights: [5.0, 10.0, 5.0, 10.0, 0.0]   # Q on y - r, y = [psi, x, y, phi, delta]
    r_weights: [0.0, 0.0]         # R on u - u_r, u = [v, phi*]
    s_weights: [0.1, 0.1]         # S on du
    v_min_factor: 0.5             # v_cmd >= 0.5 v
    v_max_factor: 1.5             # v_cmd <= 1.5 v
    phi_ref_max: 0.5235987755982988    # |phi*| <= pi/6 [rad]
    dv_max: 0.2                   # |dv| per sample [m/s]
    dphi_ref_max: 1.0471975511965976   # |dphi*| per sample <= pi/3 [rad]
    reference_mode: time          # "time" (paper) or "nearest"
    goal_radius: 1.0              # [m]
    laps: 1                       # laps of a closed path (0: endless)
    max_failures: 3               # solver failures in a row before the safe command
    state_timeout_s: 0.5          # older /bike/state: NO_STATE, nothing commanded [s]
    use_balance_status: true      # PID states from /bike/balance/status when fresh
    balance_timeout_s: 0.1        # [s]
    params_file: ""               # bike parameter YAML (empty: Table I)
    mpc_config: ""                # core YAML (empty: share/bike_mpc/config/mpc.yaml)
