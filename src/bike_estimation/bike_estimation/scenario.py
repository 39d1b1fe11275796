r"""Recorded truth runs for testing and benchmarking the estimator (no rclpy).

:func:`simulate` drives ``bike_model.plant.Plant`` (with ``PaperNoise`` disturbance) along a
track with a simple controller of its own that sees the *true* state: a lean PID
(``bike_balance.pid.BalancePid`` when available, else a plain PID with the Table II gains) and
a pure-pursuit lean setpoint :math:`\varphi^* = \arctan(v^2\kappa/g)`,
:math:`\kappa = 2\sin\alpha/L_d`.  Every 10 ms it records the true state, the commands and
sensor messages (IMU, steering encoder, wheel speed every sample, GNSS every 100 ms) from
``bike_model.sensors.SensorSuite`` when that exists (``sensors="suite"``) or from this
package's own measurement models plus white noise (``sensors="model"``, the filter's exact
noise model: used by the consistency test).

:func:`run_filter` feeds a run to a :class:`~bike_estimation.ekf.BikeEstimator` in stamp
order and returns the estimates at every control sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .measurements import imu_model
from .model import N_STATE, ModelConstants

__all__ = ["Run", "simulate", "run_filter", "demo_track", "FilterTrace"]


@dataclass
class Run:
    """A recorded simulation.

    Attributes
    ----------
    t : np.ndarray, shape (N,)
        Sample times (every ``Ts``).
    truth : np.ndarray, shape (N, 10)
        True state at ``t`` (plant state plus the true gyro biases).
    events : list of tuple
        ``(t, kind, data)`` in stamp order; kind ``imu`` (gyro, accel), ``steer`` (delta),
        ``wheel`` (speed), ``gnss`` ((lat, lon, alt, cov) or (e, n, cov) with
        ``gnss_enu=True``), ``command`` (steer_rate_cmd, speed_cmd).
    fell : bool
    completed : bool
    """

    t: np.ndarray
    truth: np.ndarray
    events: list
    fell: bool = False
    completed: bool = False
    info: dict = field(default_factory=dict)


def demo_track(ds=0.1):
    """A closed S-curve test track (xy points, m): straights, a 12 m and an 8 m radius turn."""
    pts = []
    # straight east 20 m, left 180 deg turn R=12, straight west 20 m, right-left S, back
    for s in np.arange(0.0, 20.0, ds):
        pts.append((s, 0.0))
    for a in np.arange(-math.pi / 2, math.pi / 2, ds / 12.0):
        pts.append((20.0 + 12.0 * math.cos(a), 12.0 + 12.0 * math.sin(a)))
    for s in np.arange(20.0, 0.0, -ds):
        pts.append((s, 24.0))
    for a in np.arange(math.pi / 2, 3 * math.pi / 2, ds / 12.0):
        pts.append((12.0 * math.cos(a), 12.0 + 12.0 * math.sin(a)))
    return np.array(pts)


def _track_xy(track):
    """(xy, closed) from a name (bike_model.track.load_track), a Trajectory or an array."""
    if track is None:
        return demo_track(), True
    if isinstance(track, str):
        from bike_model.track import load_track

        track = load_track(track)
    if hasattr(track, "xy"):
        return np.asarray(track.xy, float), bool(getattr(track, "closed", False))
    return np.asarray(track, float), False


class _SimplePid:
    """Fallback lean PID (Table II gains, filtered derivative on the measurement)."""

    def __init__(self, Ts=0.01):
        self.Kp, self.Ki, self.Kd, self.N = -82.6193, -69.4433, -22.4138, 234.4655
        self.Ts = Ts
        self.i = 0.0
        self.d = 0.0
        self.prev = None

    def update(self, phi_ref, phi_meas, delta_meas=None, dt=0.01):
        e = phi_ref - phi_meas
        self.i += self.Ki * dt * e
        if self.prev is not None:
            a = 1.0 / (1.0 + self.N * dt)
            self.d = a * self.d + self.Kd * (1.0 - a) / dt * (-phi_meas - self.prev)
        self.prev = -phi_meas
        return self.Kp * e + self.i + self.d


def _make_pid():
    try:
        from bike_balance.pid import BalancePid
    except ImportError:  # pragma: no cover - the balance core is part of the tree
        return _SimplePid()
    return BalancePid()


def simulate(track=None, v_kmh=14.0, seed=0, duration=None, laps=1.0, Ts=0.01,
             gnss_period=0.1, sensors="suite", params=None, disturbance=True,
             lookahead_m=None, gyro_bias=(0.0, 0.0), model_noise=None, datum=None,
             gnss_enu=False, start_offset=(0.0, 0.0, 0.0)):
    r"""Simulate the plant along ``track`` and record truth and sensor messages.

    Parameters
    ----------
    track : str, Trajectory, array (N, 2) or None
        Reference path (None: :func:`demo_track`).
    v_kmh : float
        Nominal speed [km/h].
    seed : int
        Seeds the disturbance (``PaperNoise(seed)``) and the sensor noise
        (``default_rng(seed + 1000)``).
    duration : float, optional
        Simulated time [s]; default ``laps`` times the path length over the speed.
    Ts : float
        Control and IMU/encoder period [s].
    gnss_period : float
        GNSS period [s].
    sensors : {"suite", "model"}
        ``"suite"``: ``bike_model.sensors.SensorSuite`` (falls back to ``"model"`` when the
        module is missing); ``"model"``: the estimator's own measurement models with white
        noise of the sigmas in ``model_noise``.
    disturbance : bool
        Add the Sec. V-A steer-rate disturbance.
    gyro_bias : tuple of float
        True gyro x/z biases in ``"model"`` mode [rad/s].
    model_noise : dict, optional
        Sigmas for ``"model"`` mode: ``gyro, accel, steer, wheel, gnss``.
    gnss_enu : bool
        Record GNSS as ENU (e, n, cov) instead of geodetic.
    start_offset : tuple
        (along-track offset [m], lateral [m], heading [rad]) of the initial state.

    Returns
    -------
    Run
    """
    from bike_model.noise import PaperNoise
    from bike_model.params import BikeParams
    from bike_model.plant import Plant

    params = params if params is not None else BikeParams()
    v_ref = v_kmh / 3.6
    xy, closed = _track_xy(track)
    seglen = np.hypot(*np.diff(xy, axis=0).T)
    s_arr = np.concatenate([[0.0], np.cumsum(seglen)])
    length = float(s_arr[-1])
    if duration is None:
        duration = laps * length / v_ref
    noise = PaperNoise(seed)
    plant = Plant(params, dt=1e-3, disturbance=noise.disturbance if disturbance else None)
    psi0 = math.atan2(xy[1, 1] - xy[0, 1], xy[1, 0] - xy[0, 0]) + start_offset[2]
    x0 = np.zeros(8)
    x0[0] = xy[0, 0] - math.sin(psi0) * start_offset[1] + math.cos(psi0) * start_offset[0]
    x0[1] = xy[0, 1] + math.cos(psi0) * start_offset[1] + math.sin(psi0) * start_offset[0]
    x0[2] = psi0
    x0[3] = v_ref
    plant.reset(x0)
    rng = np.random.default_rng(seed + 1000)
    k = ModelConstants.from_params(params)
    suite = None
    if datum is None:
        datum = (59.4798, 17.8286, 0.0)
    if sensors == "suite":
        try:
            from bike_model.sensors import SensorSuite
        except ImportError:
            sensors = "model"
        else:
            suite = SensorSuite(params, rng, datum=datum)
    mn = {"gyro": 0.003, "accel": 0.03, "steer": 0.0006, "wheel": 0.035, "gnss": 0.05}
    if model_noise:
        mn.update(model_noise)
    pid = _make_pid()
    Ld = lookahead_m if lookahead_m is not None else max(3.0, 1.2 * v_ref)
    n = int(round(duration / Ts))
    ts = np.empty(n)
    truth = np.zeros((n, N_STATE))
    events = []
    gnss_every = max(1, int(round(gnss_period / Ts)))
    idx_hint = 0
    phi_ref = 0.0
    fell = False
    for i in range(n):
        t = plant.t
        s = plant.state
        ts[i] = t
        truth[i, :8] = s
        truth[i, 8:] = gyro_bias
        # --- sensors at t ---
        if suite is not None:
            phi_ddot = float(plant.derivatives(s, 0.0, v_ref)[5])
            imu = suite.imu(s, plant.v_dot, phi_ddot)
            events.append((t, "imu", (np.asarray(imu.gyro, float), np.asarray(imu.accel, float))))
            events.append((t, "steer", float(suite.steer_encoder(s))))
            events.append((t, "wheel", float(suite.wheel_speed(s))))
            if i % gnss_every == 0:
                fix = suite.gnss(s)
                if gnss_enu:
                    import pymap3d

                    e, nn, _ = pymap3d.geodetic2enu(fix.lat, fix.lon, fix.alt, *datum)
                    events.append((t, "gnss", (e, nn, np.asarray(fix.cov_enu, float))))
                else:
                    events.append((t, "gnss", (fix.lat, fix.lon, fix.alt,
                                               np.asarray(fix.cov_enu, float))))
        else:
            z, _ = imu_model(k, truth[i], v_ref, (0.0, 0.0), -1.0)
            z[:3] += rng.normal(0.0, mn["gyro"], 3)
            z[3:] += rng.normal(0.0, mn["accel"], 3)
            events.append((t, "imu", (z[:3].copy(), z[3:].copy())))
            events.append((t, "steer", s[6] + rng.normal(0.0, mn["steer"])))
            events.append((t, "wheel", s[3] + rng.normal(0.0, mn["wheel"])))
            if i % gnss_every == 0:
                e = s[0] + rng.normal(0.0, mn["gnss"])
                nn = s[1] + rng.normal(0.0, mn["gnss"])
                cov = np.diag([mn["gnss"] ** 2, mn["gnss"] ** 2, 1.0])
                if gnss_enu:
                    events.append((t, "gnss", (e, nn, cov)))
                else:
                    import pymap3d

                    lat, lon, alt = pymap3d.enu2geodetic(e, nn, 0.0, *datum)
                    events.append((t, "gnss", (lat, lon, alt, cov)))
        # --- controller on the true state ---
        j, tgt = _lookahead(xy, s_arr, s[0], s[1], Ld, idx_hint, closed)
        idx_hint = j
        alpha = math.atan2(tgt[1] - s[1], tgt[0] - s[0]) - s[2]
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        kappa = 2.0 * math.sin(alpha) / Ld
        phi_des = math.atan(s[3] ** 2 * kappa / params.g)
        phi_des = max(-0.5, min(0.5, phi_des))
        phi_ref += max(-0.02, min(0.02, phi_des - phi_ref))   # rate-limited setpoint
        u = pid.update(phi_ref, s[4], s[6], Ts)
        events.append((t, "command", (float(u), v_ref)))
        plant.advance(u, v_ref, Ts)
        if plant.fallen:
            fell = True
            ts, truth = ts[: i + 1], truth[: i + 1]
            break
    return Run(t=ts, truth=truth, events=events, fell=fell, completed=not fell,
               info={"v_ref": v_ref, "datum": datum, "length": length, "sensors": sensors,
                     "x0": x0})


def _lookahead(xy, s_arr, px, py, Ld, hint, closed):
    n = len(xy)
    lo = max(0, hint - 50)
    hi = min(n, hint + 400)
    d2 = (xy[lo:hi, 0] - px) ** 2 + (xy[lo:hi, 1] - py) ** 2
    j = lo + int(np.argmin(d2))
    target_s = s_arr[j] + Ld
    if closed and target_s > s_arr[-1]:
        target_s -= s_arr[-1]
        m = int(np.searchsorted(s_arr, target_s))
    else:
        m = int(min(np.searchsorted(s_arr, target_s), n - 1))
    if closed and j > n - 5:
        j = 0
    return j, xy[m]


@dataclass
class FilterTrace:
    """Estimates of a filter run at the control samples (``t``, ``x`` (N, 10), ``P``)."""

    t: np.ndarray
    x: np.ndarray
    P: np.ndarray


def run_filter(run: Run, est, use_commands=True, transform=None) -> FilterTrace:
    """Feed ``run.events`` to ``est`` (a ``BikeEstimator``) and sample its estimate.

    Parameters
    ----------
    run : Run
    est : BikeEstimator
    use_commands : bool
        Pass the recorded commands to ``on_command``.
    transform : callable, optional
        ``(t, kind, data) -> list of (t, kind, data)`` to drop, corrupt, delay or reorder
        messages (events are then delivered in the order returned, not re-sorted).

    Returns
    -------
    FilterTrace
        Estimate at each ``run.t`` taken right after the messages of that stamp.
    """
    xs = np.zeros((len(run.t), N_STATE))
    Ps = np.zeros((len(run.t), N_STATE, N_STATE))
    ev_iter = run.events
    if transform is not None:
        out = []
        for ev in ev_iter:
            out.extend(transform(*ev))
        ev_iter = out
    i = 0
    nt = len(run.t)

    def sample_until(tt):
        nonlocal i
        while i < nt and run.t[i] < tt - 1e-12:
            e = est.estimate(run.t[i])
            xs[i] = e.state
            Ps[i] = e.cov
            i += 1

    for t, kind, data in ev_iter:
        sample_until(t)
        if kind != "command" or use_commands:
            deliver(est, t, kind, data)
    sample_until(math.inf)
    return FilterTrace(t=run.t.copy(), x=xs, P=Ps)


def deliver(est, t, kind, data) -> None:
    """Hand one ``Run.events`` entry ``(t, kind, data)`` to the matching ``on_*`` of ``est``
    (GNSS: ``(east, north, cov)`` in ENU, or ``(lat, lon, alt[, cov])``)."""
    if kind == "imu":
        est.on_imu(t, data[0], data[1])
    elif kind == "steer":
        est.on_steer(t, data)
    elif kind == "wheel":
        est.on_wheel(t, data)
    elif kind == "gnss":
        if len(data) == 3:
            est.on_gnss_enu(t, data[0], data[1], data[2])
        else:
            est.on_gnss(t, *data)
    elif kind == "command":
        est.on_command(t, *data)
    else:
        raise ValueError(f"unknown event kind {kind!r}")


def wrap(a):
    """Wrap angles to (-pi, pi]."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi
