"""``bike preflight``: the checks before a ride, over what the bike's sensors said in a window
(no ROS here: :mod:`bike_bringup.preflight_node` collects the samples and runs the steer
test). The bike stands still on its stand (sim: plant_node ``stand``; CAN: the bridge with
the bike held), nothing else commands the steer.

Each check gives PASS, WARN or FAIL with one line of why; ``bike preflight`` exits 0 only
when none FAILs. The bounds (module constants) and where they come from:

* a sensor's rate: PASS from 90 % of its nominal rate (IMU and encoders 100 Hz, GNSS 10 Hz,
  the sim's and the bike's), WARN from 50 %, FAIL below or silent;
* gravity: the accelerometer's mean norm within 0.3 m/s^2 of g at rest (the sim suite's
  accelerometer: 0.02 m/s^2 noise, no bias);
* gyro bias at rest: PASS below 0.01 rad/s on every axis (the estimator's bias prior,
  ``initial_sigma.gyro_bias_*``), WARN to 0.05, FAIL above (``bike identify noise``'s "not at
  rest" bound: the filter would start far off);
* encoders: every steer and wheel sample finite; the wheel encoder's motion is checked only
  when the wheel turned in the window (WARN "not checked" otherwise);
* GNSS: a fix (status >= FIX) in every sample, horizontal sigma from its covariance at most
  0.5 m (WARN to 2 m; the MPC's path tolerance is metres);
* steer: the response to a small steer-rate sine against Eq. 11's (A = -100, B = 100) at
  the delay that fits best: PASS up to 25 % rms deviation, WARN to 50 % (measured on the
  sim's stand in process: the ideal steer 0 %, the torque-limited motor with friction 2 %; a locked
  or disconnected steer: 100 %);
* disk: free space for the planned ride at 0.25 MB/s (a graph ride with the live view's
  frames records about 0.1-0.25 MB/s) with a factor 2 of margin;
* CAN (``--can``): the bridge's error counters: FAIL on a bus-off, WARN on error-passive
  events or error frames, a counter that does not read as a number a WARN;
* e-stop round trip (``--estop-test``): the supervisor's ``~/estop`` called, its status
  ESTOP seen by a subscriber (as the plant's or the bridge's command gate sees it) within
  150 ms (PASS: three of its 20 Hz status periods), 500 ms (WARN), else or never FAIL; then
  released by ``~/release_estop`` to STOPPED where the supervisor offers it (else WARN: the
  e-stop stays latched until the supervisor restarts); no supervisor status at all FAILs.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass

import numpy as np

__all__ = ["Check", "check_rate", "check_gravity", "check_gyro_bias", "check_encoders",
           "check_gnss", "check_steer", "check_disk", "check_can", "check_estop", "worst",
           "RATES"]

G = 9.80665
#: nominal rates [Hz]
RATES = {"imu": 100.0, "joints": 100.0, "gnss": 10.0}
RATE_PASS, RATE_WARN = 0.9, 0.5
GRAVITY_TOL = 0.3
BIAS_PASS, BIAS_WARN = 0.01, 0.05
GNSS_SIGMA_PASS, GNSS_SIGMA_WARN = 0.5, 2.0
STEER_PASS, STEER_WARN = 0.25, 0.5
ESTOP_PASS_MS, ESTOP_WARN_MS = 150.0, 500.0
RECORD_RATE_MB_S = 0.25
DISK_MARGIN = 2.0

PASS, WARN, FAIL = "PASS", "WARN", "FAIL"
_ORDER = {PASS: 0, WARN: 1, FAIL: 2}


@dataclass
class Check:
    name: str
    result: str
    why: str

    def line(self) -> str:
        return f"{self.result} {self.name}: {self.why}"


def worst(checks) -> str:
    return max((c.result for c in checks), key=_ORDER.__getitem__, default=PASS)


def check_rate(name: str, stamps, seconds: float) -> Check:
    """The rate of ``stamps`` (arrival times [s]) over a ``seconds`` window against
    :data:`RATES`."""
    nominal = RATES[name]
    n = len(stamps)
    if n == 0:
        return Check(f"{name} rate", FAIL, f"silent for {seconds:g} s")
    rate = n / seconds
    res = PASS if rate >= RATE_PASS * nominal else WARN if rate >= RATE_WARN * nominal \
        else FAIL
    return Check(f"{name} rate", res, f"{rate:.1f} Hz (nominal {nominal:g})")


def check_gravity(accel) -> Check:
    a = np.asarray(accel, float).reshape(-1, 3)
    if not len(a):
        return Check("gravity", FAIL, "no accelerometer samples")
    norm = float(np.linalg.norm(a.mean(axis=0)))
    res = PASS if abs(norm - G) <= GRAVITY_TOL else FAIL
    return Check("gravity", res, f"|a| = {norm:.3f} m/s^2 (g {G}, tolerance {GRAVITY_TOL})")


def check_gyro_bias(gyro) -> Check:
    g = np.asarray(gyro, float).reshape(-1, 3)
    if not len(g):
        return Check("gyro bias", FAIL, "no gyro samples")
    b = g.mean(axis=0)
    m = float(np.max(np.abs(b)))
    res = PASS if m < BIAS_PASS else WARN if m < BIAS_WARN else FAIL
    return Check("gyro bias", res, "mean " + ", ".join(f"{x:+.4f}" for x in b) +
                 f" rad/s at rest (pass below {BIAS_PASS}, fail above {BIAS_WARN})")


def check_encoders(steer, wheel_rate) -> Check:
    s = np.asarray(steer, float)
    w = np.asarray(wheel_rate, float)
    if not len(s):
        return Check("encoders", FAIL, "no joint states")
    bad = int(np.sum(~np.isfinite(s)) + np.sum(~np.isfinite(w)))
    if bad:
        return Check("encoders", FAIL, f"{bad} NaN/Inf readings (steer or wheel)")
    if not np.any(np.abs(w) > 0.5):
        return Check("encoders", WARN, "steer and wheel finite; the wheel did not turn, its "
                     "encoder's motion not checked (turn the wheel by hand)")
    return Check("encoders", PASS, "steer and wheel finite, the wheel encoder moves")


def check_gnss(status, sigma_m) -> Check:
    st = np.asarray(status, int)
    if not len(st):
        return Check("gnss fix", FAIL, "no fixes")
    nofix = int(np.sum(st < 0))
    if nofix:
        return Check("gnss fix", FAIL, f"{nofix} of {len(st)} samples without a fix")
    sig = np.asarray(sigma_m, float)
    sig = sig[np.isfinite(sig)]
    if not len(sig):
        return Check("gnss fix", WARN, "a fix, no covariance (the accuracy is unknown)")
    worst_sigma = float(np.max(sig))
    res = PASS if worst_sigma <= GNSS_SIGMA_PASS else WARN if worst_sigma <= GNSS_SIGMA_WARN \
        else FAIL
    return Check("gnss fix", res, f"a fix in every sample, horizontal sigma up to "
                 f"{worst_sigma:.3f} m")


def check_steer(t, rate, cmd_t, cmd_u, others: list[str] | None = None) -> Check:
    """The stand's steer test: the response to the sine against Eq. 11's (A = -100,
    B = 100) at the delay that fits best (a slow sine cannot tell A from a delay, so this
    compares rather than fits: bike_model.steer_id.eq11_deviation)."""
    from bike_model.steer_id import SteerIdError, eq11_deviation

    if others:
        return Check("steer response", FAIL, "another node commands the steer ("
                     + ", ".join(others) + "): preflight needs the controllers off")
    try:
        err, delay = eq11_deviation(t, rate, cmd_t, cmd_u)
    except SteerIdError as exc:
        return Check("steer response", FAIL, f"no response to compare: {exc}")
    res = PASS if err <= STEER_PASS else WARN if err <= STEER_WARN else FAIL
    return Check("steer response", res, f"{100 * err:.0f} % rms off Eq. 11's response to the "
                 f"sine (pass up to {100 * STEER_PASS:.0f} %), delay {1e3 * delay:.0f} ms")


def check_disk(path, ride_s: float) -> Check:
    try:
        free = shutil.disk_usage(path).free
    except OSError as exc:
        return Check("disk", FAIL, f"{path}: {exc}")
    need = ride_s * RECORD_RATE_MB_S * 1e6 * DISK_MARGIN
    res = PASS if free >= need else FAIL
    return Check("disk", res, f"{free / 1e6:.0f} MB free at {path}, {need / 1e6:.0f} MB for a "
                 f"{ride_s:g} s ride ({RECORD_RATE_MB_S} MB/s x {DISK_MARGIN:g})")


def check_can(values: dict | None) -> Check:
    """The CAN bridge's diagnostics values (its counters) from the window."""
    if values is None:
        return Check("can bus", FAIL, "no diagnostics from can_bridge_node")
    counts, unread = {}, []
    for k in ("bus_off_events", "error_passive_events", "rx_error_frames"):
        try:
            counts[k] = int(float(values.get(k, 0)))
        except (TypeError, ValueError):
            counts[k] = 0
            unread.append(k)
    off, passive, frames = counts.values()
    res = FAIL if off else WARN if passive or frames or unread else PASS
    why = f"bus-off {off}, error-passive {passive}, error frames {frames}"
    return Check("can bus", res, why + (f"; unreadable: {', '.join(unread)}" if unread else ""))



def check_estop(r: dict | None) -> Check:
    """The e-stop round trip (module docstring) from what the node saw: ``status_seen`` (a
    supervisor status came), ``estop_ms`` (call to the first ESTOP status, None: not seen),
    ``released`` (True: STOPPED after ``~/release_estop``; False: refused or not back;
    None: no such service), ``why`` (the supervisor's answer or what went wrong)."""
    name = "e-stop"
    if r is None:
        return Check(name, WARN, "not run (--estop-test, with the bike on its stand: it "
                     "latches an e-stop)")
    if not r.get("status_seen"):
        return Check(name, FAIL, "no status on /bike/supervisor/status: is the supervisor "
                     "running?")
    ms = r.get("estop_ms")
    if ms is None:
        return Check(name, FAIL, f"no ESTOP status within 1 s of ~/estop ({r.get('why')})")
    released = r.get("released")
    tail = ("released to STOPPED" if released else
            "still latched: no ~/release_estop (supervisor operator_release false); "
            "restart the supervisor" if released is None else
            f"release failed: {r.get('why')}")
    result = PASS if ms <= ESTOP_PASS_MS else WARN if ms <= ESTOP_WARN_MS else FAIL
    if result == PASS and not released:
        result = WARN
    return Check(name, result, f"ESTOP seen {ms:.0f} ms after the call "
                 f"(PASS <= {ESTOP_PASS_MS:.0f} ms); {tail}")
