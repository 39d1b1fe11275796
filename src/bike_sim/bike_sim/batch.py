"""In-process closed loop: the cores the nodes run, composed in one process with exact timing.

One run (:func:`simulate`) composes

* the plant (:class:`bike_sim.sim_plant.SimPlant`: ``bike_model.plant.Plant`` at 1 kHz RK4 with
  the Sec. V-A steer-rate disturbance and the ``SensorSuite``), commands zero-order held;
* the balance PID (``bike_balance.pid.BalancePid``) at 100 Hz;
* the MPC (``bike_mpc.tracker.MpcTracker``) at 10 Hz, every tenth balance sample;
* with ``estimator=True`` the EKF (``bike_estimation.BikeEstimator``) fed by the sensor samples
  at their rates (IMU, steer and wheel encoders 100 Hz, GNSS 10 Hz) and the commands; the
  controllers see its estimate. With ``estimator=False`` they see the true state with the
  paper's lean measurement noise (std ``10**-1.5`` deg on ``phi``).

Timing of one 10 ms tick at ``t_i = i * 0.01``: sensor samples of ``t_i`` (estimator mode) ->
estimate at ``t_i`` -> MPC step (when ``i % 10 == 0``) -> PID update -> plant integrated over
``[t_i, t_i + 0.01)`` in ten 1 ms RK4 steps with both commands held. By default there is
no computation delay (every core runs in zero simulated time); ``delay_ms`` applies the
commands of tick ``t_i`` from ``t_i + delay`` on (rounded to the 1 ms plant step; before the
first delayed command arrives the plant gets zero steer rate and the initial speed). OSQP's
wall-clock ``time_limit`` is disabled (unless a setup sets it), so the result is a pure function
of ``(track, speed, seed, setup, params, plant_params, estimator, delay_ms, noise_scale, mu)``:
the same seed gives bit-identical metrics, and the defaults give exactly the results of the
loop without these options.

Robustness options (``bike campaign``, docs/campaigns.md):

* ``plant_params``: the bike the plant simulates, when it differs from the ``params`` the
  controllers and the estimator are built with (a perturbed bike, nominal controllers).
* ``noise_scale``: multiplies the Sec. V-A steer-rate disturbance and lean noise stds and the
  sensor noise stds (gyro, accelerometer, GNSS).
* ``mu``: friction check of the point-mass approximation. The point-mass plant has no tyres, so
  the lateral force the ground must supply is taken from its state: the CoG's lateral
  acceleration ``a_lat = v psi_dot + a psi_ddot + h (phi_ddot cos(phi) - phi_dot^2 sin(phi))``
  (contact-point centripetal term, the CoG ``a`` ahead of it yawing, and the lean dynamics'
  demand), evaluated at every 10 ms tick with the plant's derivatives, against ``mu g`` (normal
  force ``m g``). A run whose ``|a_lat| / g`` exceeds ``mu`` ends as a fall with reason
  ``slide-out``. ``SimResult.lat_accel_max`` is recorded for every run (the check does not feed
  back into the dynamics).

Named setups (:func:`load_setup`): ``paper`` (Table I-III, Hp = 10, Hu = 4, Table II PID) and
``improved`` (docs/improvements.md), from ``share/bike_sim/config/sim_<name>.yaml``, or any
YAML file with the same layout.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = ["SimSetup", "SimSetupError", "SimResult", "load_setup", "simulate", "NAMED_SETUPS",
           "speed_profile_points", "plot_run"]

NAMED_SETUPS = ("paper", "improved")
MPC_TS = 0.1
BALANCE_TS = 0.01
PLANT_DT = 1e-3
_TICKS_PER_MPC = 10


class SimSetupError(ValueError):
    """A simulation setup (named configuration or file) is invalid; one-line message."""


@dataclass
class SimSetup:
    """A named configuration of the controllers (what ``--config`` selects).

    Attributes
    ----------
    name : str
    description : str
    mpc : dict
        Overrides of :class:`bike_mpc.config.MpcConfig` (``nominal_speed`` is the run's).
    balance : dict
        ``BalancePid.from_dict`` layout (``gains``, ``limits``, ``options``).
    speed_profile : dict
        Curvature-aware speed (off unless ``enabled``): ``lean_max_deg`` (the lean the profile
        allows in a curve, ``v <= sqrt(g R tan(lean_max))``), ``decel`` and ``accel`` (m/s^2,
        braking before / speeding up after a curve), ``min_factor`` (lowest speed as a
        fraction of the nominal), ``smooth_m`` (curvature smoothing window).
    estimator : dict
        Overrides of ``bike_estimation.EstimatorConfig``.
    disturbance_std : float
        Steer-rate disturbance std, rad/s (Sec. V-A: 0.701).
    lean_noise_std_deg : float
        Lean measurement noise std, deg (Sec. V-A: 10**-1.5).
    """

    name: str = "paper"
    description: str = ""
    mpc: dict = field(default_factory=dict)
    balance: dict = field(default_factory=dict)
    speed_profile: dict = field(default_factory=dict)
    estimator: dict = field(default_factory=dict)
    disturbance_std: float = 0.701
    lean_noise_std_deg: float = 10 ** -1.5

    def mpc_config(self, v: float):
        """The MPC configuration at nominal speed ``v`` (m/s)."""
        from bike_mpc.config import MpcConfig, config_from_dict

        return config_from_dict(dict(self.mpc), MpcConfig()).with_speed(v)

    def make_pid(self):
        from bike_balance.pid import BalancePid

        return BalancePid.from_dict(self.balance)

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "mpc": self.mpc,
                "balance": self.balance, "speed_profile": self.speed_profile,
                "estimator": self.estimator, "disturbance_std": self.disturbance_std,
                "lean_noise_std_deg": self.lean_noise_std_deg}


_SETUP_KEYS = {"name", "description", "mpc", "balance", "speed_profile", "estimator",
               "disturbance_std", "lean_noise_std_deg"}
_PROFILE_KEYS = {"enabled", "lean_max_deg", "decel", "accel", "min_factor", "smooth_m"}


def config_dir() -> Path:
    """``src/bike_sim/config`` in the source tree, or the installed share directory."""
    here = Path(__file__).resolve().parent.parent / "config"
    if (here / "sim_paper.yaml").exists():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("bike_sim")) / "config"
    except Exception:  # noqa: BLE001 - no ament index: the source tree is all there is
        return here


def setup_from_dict(d, source: str = "setup") -> SimSetup:
    """Build and validate a :class:`SimSetup` from a mapping (raises SimSetupError)."""
    if not isinstance(d, dict):
        raise SimSetupError(f"{source}: expected a mapping, got {type(d).__name__}")
    bad = set(d) - _SETUP_KEYS
    if bad:
        raise SimSetupError(f"{source}: unknown key(s) {sorted(bad)}")
    for key in ("mpc", "balance", "speed_profile", "estimator"):
        if d.get(key) is not None and not isinstance(d[key], dict):
            raise SimSetupError(f"{source}: {key}: expected a mapping")
    prof = dict(d.get("speed_profile") or {})
    bad = set(prof) - _PROFILE_KEYS
    if bad:
        raise SimSetupError(f"{source}: speed_profile: unknown key(s) {sorted(bad)}")
    try:
        setup = SimSetup(
            name=str(d.get("name", Path(source).stem)), description=str(d.get("description", "")),
            mpc=dict(d.get("mpc") or {}), balance=dict(d.get("balance") or {}),
            speed_profile=prof, estimator=dict(d.get("estimator") or {}),
            disturbance_std=float(d.get("disturbance_std", 0.701)),
            lean_noise_std_deg=float(d.get("lean_noise_std_deg", 10 ** -1.5)))
    except (TypeError, ValueError) as exc:
        raise SimSetupError(f"{source}: {exc}") from None
    if "nominal_speed" in setup.mpc:
        raise SimSetupError(f"{source}: mpc: nominal_speed is set by --speed-kmh, not the setup")
    # validate every part now, so a bad file fails before a sweep starts
    try:
        setup.mpc_config(14.0 / 3.6)
    except ValueError as exc:
        raise SimSetupError(f"{source}: mpc: {exc}") from None
    try:
        setup.make_pid()
    except (ValueError, TypeError) as exc:
        raise SimSetupError(f"{source}: balance: {exc}") from None
    if setup.estimator:
        try:
            from bike_estimation.config import EstimatorConfig

            EstimatorConfig.from_dict(setup.estimator)
        except (ValueError, TypeError) as exc:
            raise SimSetupError(f"{source}: estimator: {exc}") from None
    for key, lo in (("lean_max_deg", 0.0), ("decel", 0.0), ("accel", 0.0), ("min_factor", 0.0),
                    ("smooth_m", -1e-12)):
        if key in prof:
            try:
                val = float(prof[key])
            except (TypeError, ValueError):
                raise SimSetupError(f"{source}: speed_profile: {key}: not a number") from None
            if not (math.isfinite(val) and val > lo):
                raise SimSetupError(f"{source}: speed_profile: {key}: must be > {lo:g}")
    if not (math.isfinite(setup.disturbance_std) and setup.disturbance_std >= 0):
        raise SimSetupError(f"{source}: disturbance_std must be >= 0")
    if not (math.isfinite(setup.lean_noise_std_deg) and setup.lean_noise_std_deg >= 0):
        raise SimSetupError(f"{source}: lean_noise_std_deg must be >= 0")
    return setup


def load_setup(name_or_path: str | SimSetup | None) -> SimSetup:
    """A named setup (``paper``, ``improved``) or a YAML file; raises :class:`SimSetupError`."""
    if isinstance(name_or_path, SimSetup):
        return name_or_path
    if name_or_path is None:
        name_or_path = "paper"
    import yaml

    if name_or_path in NAMED_SETUPS:
        path = config_dir() / f"sim_{name_or_path}.yaml"
    else:
        path = Path(name_or_path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SimSetupError(f"{path}: cannot read config ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SimSetupError(f"{path}: invalid YAML ({exc})".replace("\n", " ")) from None
    return setup_from_dict(data, str(path) if name_or_path not in NAMED_SETUPS
                           else name_or_path)


# ---------------------------------------------------------------------------------------
# curvature-aware speed profile
# ---------------------------------------------------------------------------------------
def speed_profile(traj, v_nom: float, g: float, lean_max_deg: float = 20.0,
                  decel: float = 1.0, accel: float = 1.0, min_factor: float = 0.5,
                  smooth_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Speed limit along the track: ``v(s) = min(v_nom, sqrt(g R tan(phi_max)))``.

    The steady-turn lean of the point-mass model is ``tan(phi) = v^2 / (g R)``, so
    ``v_max = sqrt(g R tan(phi_max))`` keeps the lean of a curve of radius ``R`` at
    ``phi_max``. Braking before a curve (``decel``) and speeding up after it (``accel``) are
    added by forward/backward passes of ``v^2 <= v_next^2 + 2 a ds``.

    Returns
    -------
    s, v : ndarray
        Arc length grid of the trajectory and the speed there (m/s).
    """
    s = np.asarray(traj.s, float)
    kappa = np.abs(np.asarray(traj.kappa, float))
    if smooth_m > 0 and len(s) > 3:
        ds = float(np.median(np.diff(s)))
        w = max(1, int(round(smooth_m / ds)))
        # the curve speed must hold over the whole curve: take the max over a window
        pad = np.pad(kappa, w, mode="wrap" if traj.closed else "edge")
        kappa = np.lib.stride_tricks.sliding_window_view(pad, 2 * w + 1).max(axis=1)
    tanp = math.tan(math.radians(lean_max_deg))
    with np.errstate(divide="ignore"):
        vmax = np.sqrt(g * tanp / np.maximum(kappa, 1e-9))
    v = np.clip(vmax, min_factor * v_nom, v_nom)
    ds = np.diff(s)
    for i in range(len(v) - 2, -1, -1):  # braking before the curve
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * decel * ds[i]))
    for i in range(1, len(v)):  # limited acceleration after it
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2 * accel * ds[i - 1]))
    return s, v


def speed_profile_points(traj, v_nom: float, Ts: float, g: float, **kw) -> np.ndarray:
    """Reference points ``[psi, x, y]`` one sample apart along the speed profile:
    ``s_{k+1} = s_k + v(s_k) Ts`` (the time-indexed reference of the paper with a variable
    speed). One lap of a closed track, ending on the start point."""
    s_grid, v_grid = speed_profile(traj, v_nom, g, **kw)
    length = float(traj.length)
    pts_s = [0.0]
    while pts_s[-1] < length:
        vk = float(np.interp(pts_s[-1], s_grid, v_grid))
        pts_s.append(pts_s[-1] + max(vk, 0.1) * Ts)
    pts_s[-1] = min(pts_s[-1], length)
    if pts_s[-1] - pts_s[-2] < 0.2 * v_nom * Ts:
        pts_s.pop(-2)
    s_arr = np.array(pts_s)
    x, y, psi, _ = traj.interpolate(s_arr % length if traj.closed else s_arr)
    if traj.closed:
        x, y = np.asarray(x, float).copy(), np.asarray(y, float).copy()
        x[-1], y[-1] = traj.xy[0]
    psi = np.unwrap(np.asarray(psi, float))
    return np.column_stack([psi, x, y])


# ---------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------
@dataclass
class SimResult:
    """One closed-loop run.

    ``metrics`` is a :class:`bike_model.metrics.RunMetrics` (Eq. 24 MSE over the MPC samples
    against the reference point the MPC used, Eq. 25 Hausdorff and cross-track over the
    100 Hz path). The time series are at 100 Hz (``t``, ``truth`` rows
    ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]``, ``phi_ref``, ``v_cmd``) and 10 Hz
    (``mpc_t``, ``ref_xy``).
    """

    track: str
    speed_kmh: float
    seed: int
    setup: str
    estimator: bool
    metrics: object
    goal_reached: bool
    fell: bool
    t: np.ndarray
    truth: np.ndarray
    phi_ref: np.ndarray
    v_cmd: np.ndarray
    mpc_t: np.ndarray
    ref_xy: np.ndarray
    mpc_status: list
    est_error_rms: dict = field(default_factory=dict)
    mpc_solve_ms_p50: float = math.nan
    #: ``""`` (no fall), ``"lean"`` (|phi| beyond the fall angle) or ``"slide-out"``
    #: (lateral friction demand above ``mu``, see the module docstring)
    fall_reason: str = ""
    #: max |lateral acceleration of the CoG| over the 10 ms ticks, m/s^2
    lat_accel_max: float = math.nan
    #: ``lat_accel_max / (mu g)`` when ``mu`` was given, else NaN
    friction_use: float = math.nan

    def summary(self) -> dict:
        """The ``bike sim --json`` object."""
        m = self.metrics
        return {"completed": bool(m.completed), "fell": bool(m.fell), "mse": float(m.mse),
                "hausdorff_m": float(m.hausdorff_m),
                "cross_track_rms_m": float(m.cross_track_rms_m),
                "sim_time_s": float(m.sim_time_s), "wall_time_s": float(m.wall_time_s)}


def _trajectory(track):
    from bike_model.track import load_track

    if hasattr(track, "xy"):
        return track, (getattr(track, "name", "") or "track")
    traj = load_track(str(track))
    return traj, str(track)


def _lat_accel(plant, h: float, a: float, b: float, p: float, vcmd: float) -> float:
    """Lateral acceleration of the point mass (CoG) from the plant state and its
    derivatives at the last applied input (see the module docstring)."""
    s = plant.state
    d = plant.derivatives(s, plant.last_input, vcmd)
    v, phi, phid, dl, dld = float(s[3]), float(s[4]), float(s[5]), float(s[6]), float(s[7])
    cphi = math.cos(phi)
    sigma = math.tan(dl) * p / cphi
    omega = p * dld / (math.cos(dl) ** 2 * cphi) + sigma * math.tan(phi) * phid
    psi_ddot = (float(d[3]) * sigma + v * omega) / b
    return (v * float(d[2]) + a * psi_ddot
            + h * (float(d[5]) * cphi - phid * phid * math.sin(phi)))


def simulate(track, speed_kmh: float, seed: int = 0, setup=None, params=None,
             estimator: bool = False, t_max: float | None = None, *,
             plant_params=None, delay_ms: float = 0.0, noise_scale: float = 1.0,
             mu: float | None = None) -> SimResult:
    """Run one closed loop until the goal, a fall or ``t_max``.

    Parameters
    ----------
    track : str or Trajectory
        Built-in name, track file, or a loaded trajectory.
    speed_kmh : float
        Nominal speed.
    seed : int
        Noise seed (disturbance, lean noise, sensor noise all spawned from it).
    setup : SimSetup, str or None
        Named setup, YAML file, or a setup (default ``paper``).
    params : BikeParams, str or None
        Bike parameters or a parameter YAML (default Table I).
    estimator : bool
        Controllers see the EKF estimate (True) or the true state with lean noise (False).
    t_max : float, optional
        Simulated time limit; default ``2.5 length / v + 20`` s.
    plant_params : BikeParams, str or None
        The simulated bike when it differs from ``params`` (which the controllers and the
        estimator use); default ``params``.
    delay_ms : float
        Computation/actuation delay: the commands of a tick reach the plant this much later
        (rounded to the 1 ms plant step; default 0).
    noise_scale : float
        Factor on the disturbance, lean-noise and sensor-noise stds (default 1).
    mu : float, optional
        Friction coefficient of the point-mass friction check (default: no check).
    """
    from bike_model.params import BikeParams, load_params
    from bike_model.units import kmh_to_ms
    from bike_mpc.state import state_from_plant
    from bike_mpc.tracker import MpcTracker
    from bike_sim.sim_plant import SimPlant, SimPlantConfig

    wall0 = time.perf_counter()
    setup = load_setup(setup)
    if params is None:
        params = BikeParams()
    elif isinstance(params, (str, Path)):
        params = load_params(params)
    if plant_params is None:
        plant_params = params
    elif isinstance(plant_params, (str, Path)):
        plant_params = load_params(plant_params)
    if not (math.isfinite(delay_ms) and delay_ms >= 0):
        raise ValueError(f"delay_ms must be >= 0, got {delay_ms}")
    if not (math.isfinite(noise_scale) and noise_scale >= 0):
        raise ValueError(f"noise_scale must be >= 0, got {noise_scale}")
    if mu is not None and not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be > 0, got {mu}")
    delay_steps = int(round(delay_ms * 1e-3 / PLANT_DT))
    if noise_scale != 1.0:
        setup = replace(setup, disturbance_std=setup.disturbance_std * noise_scale,
                        lean_noise_std_deg=setup.lean_noise_std_deg * noise_scale)
    traj, track_name = _trajectory(track)
    v = kmh_to_ms(speed_kmh)
    cfg = setup.mpc_config(v)
    if "time_limit" not in setup.mpc:
        # OSQP's wall-clock limit would make a run depend on the machine's load; in
        # simulated time there is no deadline (max_iter still bounds every solve)
        cfg = replace(cfg, time_limit=0.0)
    pid = setup.make_pid()
    gains = pid.gains
    trk = MpcTracker(params, gains, cfg)
    prof = dict(setup.speed_profile)
    if prof.pop("enabled", False):
        pts = speed_profile_points(traj, v, cfg.Ts, params.g, **prof)
        trk.set_path(pts, closed=False)
    else:
        trk.set_path(traj)
    if t_max is None:
        t_max = 2.5 * traj.length / v + 20.0

    sim_cfg = SimPlantConfig(dt=PLANT_DT, seed=int(seed), disturbance=setup.disturbance_std > 0)
    x0 = (float(traj.xy[0, 0]), float(traj.xy[0, 1]), float(traj.psi[0]))
    sim = SimPlant(plant_params, sim_cfg, x0=x0, v0=v)
    if noise_scale != 1.0:
        sens = sim.sensors
        for attr in ("gyro_noise_std", "accel_noise_std", "gnss_sigma_m", "gnss_sigma_up_m"):
            setattr(sens, attr, getattr(sens, attr) * noise_scale)
    noise = sim.noise
    noise.disturbance_std = setup.disturbance_std  # PaperNoise scales its unit samples
    noise.lean_noise_std_rad = math.radians(setup.lean_noise_std_deg)
    plant = sim.plant
    sim.held = False  # no launch rig: the controllers run from t = 0

    est = None
    if estimator:
        from bike_estimation.config import EstimatorConfig
        from bike_estimation.ekf import BikeEstimator
        from bike_model.geo import DEFAULT_DATUM

        ecfg = dict(setup.estimator)
        ecfg.setdefault("datum", list(getattr(sim.sensors, "datum", DEFAULT_DATUM)))
        ecfg_obj = EstimatorConfig.from_dict(ecfg)
        s0 = plant.state
        P0 = np.diag(np.array([0.05, 0.05, 0.01, 0.05, 0.01, 0.02, 0.005, 0.05, 0.002,
                               0.002]) ** 2)
        est = BikeEstimator(params, ecfg_obj, x0=np.concatenate([s0, [0.0, 0.0]]), P0=P0,
                            t0=0.0)

    n_ticks = int(math.ceil(t_max / BALANCE_TS))
    ts = np.empty(n_ticks + 1)
    truth = np.empty((n_ticks + 1, 8))
    phi_refs = np.empty(n_ticks + 1)
    v_cmds = np.empty(n_ticks + 1)
    mpc_t, bike_xy, ref_xy, statuses, solve_ms = [], [], [], [], []
    est_err = []
    phi_ref, v_cmd = 0.0, v
    goal = False
    n = 0
    # delayed commands: (u, v_cmd) of the last ticks, newest last; before the first one
    # arrives the plant gets no steer rate and the initial speed
    ticks_late, sub_steps = divmod(delay_steps, _TICKS_PER_MPC)
    pending = [(0.0, v)] * (ticks_late + 1) if delay_steps else None
    ph, pa, pb, pp = plant_params.h, plant_params.a, plant_params.b, plant_params.p
    lat_max = 0.0
    slide = False
    for i in range(n_ticks):
        t = i * BALANCE_TS
        s = plant.state
        if est is not None:
            samples = sim.sensors.poll(t, s, plant.v_dot if i else 0.0, plant.distance)
            if "imu" in samples:
                imu = samples["imu"]
                est.on_imu(t, imu.gyro, imu.accel)
                est.on_steer(t, samples["steer"])
                est.on_wheel(t, samples["wheel_speed"])
            if "gnss" in samples:
                fix = samples["gnss"]
                est.on_gnss(t, fix.lat, fix.lon, fix.alt, fix.cov_enu)
            e = est.estimate(t)
            seen = e.plant_state
            phi_meas, delta_meas = float(seen[4]), float(seen[6])
            if i % _TICKS_PER_MPC == 0:
                est_err.append(seen - s)
        else:
            seen = s
            phi_meas = float(s[4]) + noise.lean_noise()
            delta_meas = float(s[6])
        if i % _TICKS_PER_MPC == 0:
            mpc_seen = seen.copy()
            mpc_seen[4] = phi_meas
            res = trk.step(state_from_plant(mpc_seen, pid.diagnostics if i else None, gains), t)
            statuses.append(res.status)
            if res.goal_reached:
                goal = True
                ts[n], truth[n], phi_refs[n], v_cmds[n] = t, s, phi_ref, v_cmd
                n += 1
                break
            mpc_t.append(t)
            bike_xy.append(s[:2].copy())
            ref_xy.append(res.reference_xy[0] if len(res.reference_xy) else s[:2].copy())
            solve_ms.append(res.solve_time_s * 1e3)
            phi_ref, v_cmd = res.phi_ref, res.v_cmd
        u = pid.update(phi_ref, phi_meas, delta_meas, BALANCE_TS)
        ts[n], truth[n], phi_refs[n], v_cmds[n] = t, s, phi_ref, v_cmd
        n += 1
        if est is not None:
            est.on_command(t, u, v_cmd)
        if pending is None:
            plant.advance(u, v_cmd, BALANCE_TS)
            applied_v = v_cmd
        else:
            # the tick's first sub_steps ms still get the command of ticks_late + 1 ticks
            # ago, the rest the one of ticks_late ticks ago
            pending.append((u, v_cmd))
            old, new = pending[0], pending[1]
            if sub_steps:
                plant.advance(old[0], old[1], sub_steps * PLANT_DT)
            if not plant.fallen and sub_steps < _TICKS_PER_MPC:
                plant.advance(new[0], new[1], (_TICKS_PER_MPC - sub_steps) * PLANT_DT)
            applied_v = new[1]
            pending.pop(0)
        if not plant.fallen:
            a_lat = abs(_lat_accel(plant, ph, pa, pb, pp, applied_v))
            if a_lat > lat_max:
                lat_max = a_lat
            if mu is not None and a_lat > mu * plant_params.g:
                slide = True
        if plant.fallen or slide:
            ts[n], truth[n], phi_refs[n], v_cmds[n] = plant.t, plant.state, phi_ref, v_cmd
            n += 1
            break

    from bike_model.metrics import cross_track, evaluate_run, hausdorff_ridden, reached_goal

    fell = bool(plant.fallen or slide)
    fall_reason = "slide-out" if slide else ("lean" if fell else "")
    path = truth[:n, :2]
    bxy = np.array(bike_xy) if bike_xy else path[:1]
    rxy = np.array(ref_xy) if ref_xy else path[:1]
    sim_time = len(bike_xy) * MPC_TS
    wall = time.perf_counter() - wall0
    m = evaluate_run(bxy, rxy, traj, MPC_TS, fell, sim_time, wall)
    # Hausdorff and cross-track over the 100 Hz path, not the 10 Hz samples
    m.hausdorff_m = hausdorff_ridden(path, traj)
    m.cross_track_rms_m, m.cross_track_max_m = cross_track(path, traj)
    m.completed = bool(goal and not fell and (m.completed or reached_goal(path, traj)))
    err = {}
    if est_err:
        ea = np.array(est_err)
        err = {"pos_m": float(np.sqrt(np.mean(ea[:, 0] ** 2 + ea[:, 1] ** 2))),
               "phi_deg": float(np.degrees(np.sqrt(np.mean(ea[:, 4] ** 2))))}
    return SimResult(track=track_name, speed_kmh=float(speed_kmh), seed=int(seed),
                     setup=setup.name, estimator=bool(estimator), metrics=m,
                     goal_reached=goal, fell=fell, t=ts[:n], truth=truth[:n].copy(),
                     phi_ref=phi_refs[:n], v_cmd=v_cmds[:n], mpc_t=np.array(mpc_t),
                     ref_xy=rxy, mpc_status=statuses, est_error_rms=err,
                     mpc_solve_ms_p50=float(np.median(solve_ms)) if solve_ms else math.nan,
                     fall_reason=fall_reason, lat_accel_max=float(lat_max),
                     friction_use=(float(lat_max / (mu * plant_params.g)) if mu is not None
                                   else math.nan))


# ---------------------------------------------------------------------------------------
# figure of one run
# ---------------------------------------------------------------------------------------
def plot_run(result: SimResult, traj, out_png, title: str = "") -> None:
    """Reference and ridden path over the track; lean, steer and speed over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 7))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(traj.xy[:, 0], traj.xy[:, 1], color="0.7", lw=6, label="track", zorder=1)
    if len(result.ref_xy):
        ax.plot(result.ref_xy[:, 0], result.ref_xy[:, 1], "r--", lw=1, label="reference")
    ax.plot(result.truth[:, 0], result.truth[:, 1], "b-", lw=1, label="bike")
    if result.fell:
        ax.plot(*result.truth[-1, :2], "kx", ms=12, mew=3, label="fall")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    m = result.metrics
    ax.set_title(title or f"{result.track} {result.speed_kmh:g} km/h seed {result.seed} "
                 f"({result.setup})\nMSE {m.mse:.4f} m^2, Hausdorff {m.hausdorff_m:.2f} m, "
                 f"{'completed' if m.completed else 'NOT completed'}", fontsize=9)
    t = result.t
    ax1 = fig.add_subplot(3, 2, 2)
    ax1.plot(t, np.degrees(result.truth[:, 4]), label="lean")
    ax1.plot(t, np.degrees(result.phi_ref), "--", label="lean setpoint")
    ax1.set_ylabel("deg")
    ax1.legend(fontsize=8)
    ax2 = fig.add_subplot(3, 2, 4, sharex=ax1)
    ax2.plot(t, np.degrees(result.truth[:, 6]), label="steer")
    ax2.set_ylabel("steer [deg]")
    ax3 = fig.add_subplot(3, 2, 6, sharex=ax1)
    ax3.plot(t, result.truth[:, 3] * 3.6, label="speed")
    ax3.plot(t, result.v_cmd * 3.6, "--", label="command")
    ax3.set_ylabel("km/h")
    ax3.set_xlabel("t [s]")
    ax3.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
