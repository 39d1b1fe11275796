"""The Carvallo-Whipple bicycle as a plant: constrained dynamics, contact forces, falls.

The equations come from :mod:`bike_model.whipple_derive` (Kane's method, nine coordinates,
six contact-velocity constraints) through the generated code of
:mod:`bike_model.whipple_codegen`. At every evaluation, from the integrated state
``x = [q1..q8, u4, u6, u7]`` (rear contact x, y, yaw, roll, pitch, rear wheel, steer, front
wheel; roll, rear wheel and steer rates; benchmark axes, z down):

1. the pitch ``q5`` solves the holonomic constraint ``h(q4, q5, q7) = 0`` (Newton);
2. the dependent speeds ``u1, u2, u3, u5, u8, u9`` solve ``A(q) u = 0``;
3. the accelerations, the contact forces on both wheels (the constraints' Lagrange
   multipliers, in N's axes) and the actuator torques solve one 17x17 linear system
   (``csrc/whipple_rt.c`` writes it out): the unconstrained equations
   ``M du = f + A^T lambda + Q``, the differentiated constraints ``A du + b = 0`` and one row
   per actuator, either a torque (free) or a servo (motion prescribed, torque unknown).

Actuation as on the bike (:class:`WhipplePlant`): the steer motor drives the steer angle
with Eq. 11 (``d(delta_dot)/dt = -100 delta_dot + 100 u``, ``u`` the desired steer rate plus
the Sec. V-A disturbance, saturated), the rear wheel follows the drive model
(``v' = clip((v_cmd - v) / tau, +-a_max)``); both are servo rows, so the steer torque and
the drive torque are outputs. Roll is the only free degree of freedom, as on the bike.

Tyres and falls. Each wheel's contact force is split into normal ``N``, lateral (along the
ground-plane direction of the axle) and longitudinal parts at the start of every step. The
tyres roll without slip while ``|F_lat| <= mu N``; where a wheel needs more (or lifts off,
``N <= 0``), it slides and the run ends as a fall with reason ``slide-out``. A fall by
``lean`` is the frame reaching the ground: a handlebar grip (:data:`GRIP_HALF_WIDTH_M` from
the steer axis, at the height of the rear frame's centre of mass) touches it. The friction use
``max |F_lat| / (mu N)`` of each wheel is kept over the run.

Conventions towards the rest of the stack: :attr:`WhipplePlant.state` is the point-mass
plant's vector ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]`` in its conventions (ENU,
``phi > 0`` leans left, ``delta > 0`` steers left, :mod:`bike_model.plant`), so
``x = q1, y = -q2, psi = -q3, phi = -q4, delta = -q7`` and ``v = -rR (u5 + u6)``, the forward
speed of the rear contact point.

Back ends: the compiled C library (rides), or the generated Python code (fallback, about
1000x slower, and the reference the tests compare the C code with; with ``cmath`` it also
carries complex numbers for complex-step linearisation, :mod:`bike_model.whipple_linear`).
"""

from __future__ import annotations

import cmath
import ctypes
import math
from dataclasses import dataclass

import numpy as np

from .params import BikeParams
from .whipple_codegen import ensure_built
from .whipple_derive import GRIP_HALF_WIDTH_M, PARAM_NAMES
from .whipple_params import as_array, resolve

__all__ = ["WhippleModel", "WhipplePlant", "WhippleError", "CFG", "OUT", "FALL_REASONS",
           "TYRE_RELAXATION_M",
           "GRIP_HALF_WIDTH_M", "PARAM_NAMES"]

CFG = ("steer_mode", "drive_mode", "roll_torque", "steer_torque", "drive_torque", "steer_cmd",
       "motor_a", "motor_b", "v_cmd", "drive_tau", "max_accel", "mu", "steer_limit",
       "rate_limit", "friction_check", "lean_check", "relax")
OUT = ("steps", "status", "fu_rear", "fu_front", "n_rear", "n_front", "lat_rear", "lat_front",
       "long_rear", "long_front", "steer_torque", "drive_torque", "distance", "input", "v_dot",
       "grip_min", "raw_rear", "raw_front", "yaw_acc", "roll_acc")
_CI = {k: i for i, k in enumerate(CFG)}
_OI = {k: i for i, k in enumerate(OUT)}
#: status codes of an advance -> fall reason
FALL_REASONS = {1: "lean", 2: "slide-out", 3: "slide-out", 4: "numerical"}
_FU_LIFT_OFF = 1.0e3
#: Lateral relaxation length of the tyres, m: the distance a tyre rolls before its lateral
#: force reaches 63 % of a new demand (Pacejka 2006). VTI Rapport 952 (2017) estimates
#: 0.2-0.3 m for a bicycle tyre and reports the one earlier measurement 2-3 times lower; the
#: lower figure is used (the tyre passes demand spikes on sooner: the stricter check).
TYRE_RELAXATION_M = 0.1
_DEP = (0, 1, 2, 4, 7, 8)
_IND = (3, 5, 6)


class WhippleError(RuntimeError):
    """The model cannot be evaluated (e.g. no pitch solves the contact constraint)."""


def _namespace(mod) -> dict:
    return {"sin": mod.sin, "cos": mod.cos, "sqrt": mod.sqrt, "tan": mod.tan, "pow": pow}


def _load_python(path, mod) -> dict:
    ns = _namespace(mod)
    exec(compile(path.read_text(), str(path), "exec"), ns)  # noqa: S102 - our generated code
    return ns


class _Lib:
    """The compiled back end (ctypes)."""

    def __init__(self, path):
        lib = ctypes.CDLL(str(path))
        dp = ctypes.POINTER(ctypes.c_double)
        lib.wh_advance.argtypes = [dp, dp, dp, ctypes.c_int, ctypes.c_double, dp, dp, dp]
        lib.wh_advance.restype = ctypes.c_int
        lib.wh_eval_state.argtypes = [dp, dp, dp, dp, dp, dp, dp]
        lib.wh_eval_state.restype = ctypes.c_int
        if lib.wh_cfg_n() != len(CFG) or lib.wh_out_n() != len(OUT):
            raise WhippleError("the compiled Whipple library does not match this module")
        self.lib = lib


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class WhippleModel:
    """The Whipple bicycle's equations for one parameter set.

    Parameters
    ----------
    params : str, path or dict
        ``benchmark``, ``paper``, a YAML file or a mapping (:mod:`bike_model.whipple_params`).
    backend : {"auto", "c", "python"}
        ``auto`` uses the compiled library when it exists, else the generated Python.
    """

    def __init__(self, params="benchmark", backend: str = "auto"):
        self.values = resolve(params)
        self.p = as_array(self.values)
        self.rR = self.values["rR"]
        d = ensure_built()
        self._py = _load_python(d / "whipple_gen.py", math)
        self._pyc = None
        self._gen_dir = d
        self.lib = None
        if backend not in ("auto", "c", "python"):
            raise ValueError("backend must be auto, c or python")
        so = d / "libwhipple.so"
        if backend in ("auto", "c") and so.exists():
            self.lib = _Lib(so).lib
        elif backend == "c":
            err = d / "compile_error.txt"
            why = err.read_text().strip() if err.exists() else "no compiled library"
            raise WhippleError(f"C back end not available: {why}")
        self.backend = "c" if self.lib is not None else "python"

    # ------------------------------------------------------------ configuration
    @staticmethod
    def config(**kw) -> np.ndarray:
        """A configuration vector (:data:`CFG`); defaults: free (torque) actuators, zero
        torques, Eq. 11 motor constants, mu 0.7, no fall checks, tyre relaxation length
        :data:`TYRE_RELAXATION_M`."""
        base = {"steer_mode": 0.0, "drive_mode": 0.0, "motor_a": -100.0, "motor_b": 100.0,
                "drive_tau": 0.5, "max_accel": 1.5, "mu": 0.7, "steer_limit": math.pi,
                "rate_limit": 1e9, "friction_check": 0.0, "lean_check": 0.0,
                "relax": TYRE_RELAXATION_M}
        for k, v in kw.items():
            if k not in _CI:
                raise KeyError(f"unknown config key {k!r}")
            base[k] = float(v)
        cfg = np.zeros(len(CFG))
        for k, v in base.items():
            cfg[_CI[k]] = v
        return cfg

    # ------------------------------------------------------ reference (Python)
    def _gen(self, complex_: bool) -> dict:
        if not complex_:
            return self._py
        if self._pyc is None:
            self._pyc = _load_python(self._gen_dir / "whipple_gen.py", cmath)
        return self._pyc

    def pitch(self, q, gen=None) -> None:
        """Solve the pitch ``q[4]`` in place (Newton from its current value)."""
        g = gen if gen is not None else self._py
        h, dh = [0.0], [0.0]
        for _ in range(30):
            g["wh_hol"](self.p, q, h, dh)
            step = h[0] / dh[0]
            q[4] -= step
            if abs(step) < 1e-14:
                return
        raise WhippleError("no pitch satisfies the front contact constraint")

    def speeds(self, q, u, gen=None) -> np.ndarray:
        """Fill the dependent speeds of ``u`` from ``u4, u6, u7``; return ``A`` (6x9)."""
        g = gen if gen is not None else self._py
        dt = np.result_type(q.dtype, u.dtype)
        a = np.zeros(54, dtype=dt)
        g["wh_A"](self.p, q, a)
        a = a.reshape(6, 9)
        rhs = -a[:, list(_IND)] @ u[list(_IND)]
        u[list(_DEP)] = np.linalg.solve(a[:, list(_DEP)], rhs)
        return a

    def accelerations(self, q, u, a, cfg, gen=None) -> np.ndarray:
        """The 17 unknowns ``z`` (du/dt, contact forces, drive and steer torques)."""
        g = gen if gen is not None else self._py
        dt = np.result_type(q.dtype, u.dtype, cfg.dtype)
        m = np.zeros(81, dtype=dt)
        f = np.zeros(9, dtype=dt)
        b = np.zeros(6, dtype=dt)
        g["wh_dyn"](self.p, q, u, m, f, b)
        k = np.zeros((17, 17), dtype=dt)
        z = np.zeros(17, dtype=dt)
        k[:9, :9] = m.reshape(9, 9)
        k[:9, 9:15] = -a.T
        k[5, 15] = -1.0
        k[6, 16] = -1.0
        z[:9] = f
        z[3] += cfg[_CI["roll_torque"]]
        k[9:15, :9] = a
        z[9:15] = -b
        if cfg[_CI["drive_mode"]].real > 0.5:
            k[15, 4] = k[15, 5] = self.rR
            v = -self.rR * (u[4] + u[5])
            vd = (cfg[_CI["v_cmd"]] - v) / cfg[_CI["drive_tau"]]
            lim = cfg[_CI["max_accel"]].real
            if vd.real > lim:
                vd = lim
            elif vd.real < -lim:
                vd = -lim
            z[15] = -vd
        else:
            k[15, 15] = 1.0
            z[15] = cfg[_CI["drive_torque"]]
        if cfg[_CI["steer_mode"]].real > 0.5:
            k[16, 6] = 1.0
            z[16] = cfg[_CI["motor_a"]] * u[6] + cfg[_CI["motor_b"]] * cfg[_CI["steer_cmd"]]
        else:
            k[16, 16] = 1.0
            z[16] = cfg[_CI["steer_torque"]]
        return np.linalg.solve(k, z)

    def evaluate(self, x, cfg, complex_: bool = False):
        """Reference evaluation at the integrated state ``x`` (its first 11 entries):
        ``(q, u, z, dx)``, ``dx`` the rates of those 11."""
        g = self._gen(complex_)
        dt = complex if complex_ else float
        x = np.asarray(x, dtype=dt)[:11]
        cfg = np.asarray(cfg, dtype=dt)
        q = np.zeros(9, dtype=dt)
        q[:8] = x[:8]
        self.pitch(q, g)
        u = np.zeros(9, dtype=dt)
        u[3], u[5], u[6] = x[8], x[9], x[10]
        a = self.speeds(q, u, g)
        z = self.accelerations(q, u, a, cfg, g)
        dx = np.concatenate([u[:8], [z[3], z[5], z[6]]])
        return q, u, z, dx

    def aux(self, q) -> np.ndarray:
        """Grip heights (2), front axle E.y in N (3), front contact - rear contact (3), V."""
        out = np.zeros(9)
        self._py["wh_aux"](self.p, np.asarray(q, dtype=float), out)
        return out

    def energy(self, q, u) -> float:
        """Kinetic plus gravitational potential energy, J."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        m = np.zeros(81)
        f = np.zeros(9)
        b = np.zeros(6)
        self._py["wh_dyn"](self.p, q, u, m, f, b)
        return float(0.5 * u @ m.reshape(9, 9) @ u + self.aux(q)[8])

    # ------------------------------------------------------------ integration
    def advance(self, x: np.ndarray, cfg: np.ndarray, n: int, h: float, dist=None):
        """Advance ``x`` in place by ``n`` RK4 steps; return ``(out, u)`` (:data:`OUT`)."""
        out = np.zeros(len(OUT))
        u = np.zeros(9)
        if self.lib is not None:
            d = None if dist is None else np.ascontiguousarray(dist, dtype=float)
            self.lib.wh_advance(_ptr(self.p), _ptr(cfg), _ptr(x), int(n), float(h),
                                None if d is None else _ptr(d), _ptr(out), _ptr(u))
            return out, u
        return self._advance_py(x, cfg, n, h, dist, out)

    def _advance_py(self, x, cfg, n, h, dist, out):
        """The same steps as ``wh_advance`` in C (fallback back end)."""
        cmd = cfg[_CI["steer_cmd"]]
        lim = cfg[_CI["rate_limit"]]
        peak = {"fu_rear": 0.0, "fu_front": 0.0, "raw_rear": 0.0, "raw_front": 0.0}
        distance = 0.0
        status = 0
        inp = max(-lim, min(lim, cmd))
        u = np.zeros(9)
        i = 0
        for i in range(n + 1):  # noqa: B007 - i is the step count after the loop
            d_i = cmd + (dist[i] if dist is not None and i < n else 0.0)
            d_i = max(-lim, min(lim, d_i))
            if i < n:
                inp = d_i
            cfg[_CI["steer_cmd"]] = d_i
            try:
                q, u, z, k1 = self.evaluate(x[:11], cfg)
            except (WhippleError, np.linalg.LinAlgError):
                status = 4
                break
            x[4] = q[4]
            self._forces(q, z, out)
            if i == n:
                break
            status = self._tyres(x, u, cfg, h, out, peak)
            if status:
                break
            v1 = -self.rR * (u[4] + u[5])
            ks, vs = [k1], [v1]
            try:
                for frac in (0.5, 0.5, 1.0):
                    _, uu, _, kk = self.evaluate(x[:11] + frac * h * ks[-1], cfg)
                    ks.append(kk)
                    vs.append(-self.rR * (uu[4] + uu[5]))
            except (WhippleError, np.linalg.LinAlgError):
                status = 4
                break
            x[:11] += h / 6.0 * (ks[0] + 2.0 * (ks[1] + ks[2]) + ks[3])
            distance += h / 6.0 * (vs[0] + 2.0 * (vs[1] + vs[2]) + vs[3])
            sl = cfg[_CI["steer_limit"]]
            if x[6] > sl:
                x[6] = sl
                x[10] = min(x[10], 0.0)
            elif x[6] < -sl:
                x[6] = -sl
                x[10] = max(x[10], 0.0)
        cfg[_CI["steer_cmd"]] = cmd
        out[_OI["steps"]] = min(i, n)
        out[_OI["status"]] = status
        for k, v in peak.items():
            out[_OI[k]] = v
        out[_OI["distance"]] = distance
        out[_OI["input"]] = inp
        return out, u

    def _forces(self, q, z, out) -> None:
        aux = self.aux(q)
        c3, s3 = math.cos(q[2]), math.sin(q[2])
        out[_OI["n_rear"]] = -z[11]
        out[_OI["lat_rear"]] = -s3 * z[9] + c3 * z[10]
        out[_OI["long_rear"]] = c3 * z[9] + s3 * z[10]
        nrm = math.hypot(aux[2], aux[3])
        lx, ly = aux[2] / nrm, aux[3] / nrm
        out[_OI["n_front"]] = -z[14]
        out[_OI["lat_front"]] = lx * z[12] + ly * z[13]
        out[_OI["long_front"]] = ly * z[12] - lx * z[13]
        out[_OI["steer_torque"]] = z[16]
        out[_OI["drive_torque"]] = z[15]
        out[_OI["grip_min"]] = min(aux[0], aux[1])
        out[_OI["v_dot"]] = -self.rR * (z[4] + z[5])
        out[_OI["yaw_acc"]] = z[2]
        out[_OI["roll_acc"]] = z[3]

    def _tyres(self, x, u, cfg, h, out, peak) -> int:
        """Tyre lag over one step and the fall checks (status code)."""
        mu = cfg[_CI["mu"]]
        demand = []
        for lat, nn in (("lat_rear", "n_rear"), ("lat_front", "n_front")):
            nv = out[_OI[nn]]
            lv = out[_OI[lat]]
            if nv > 0:
                demand.append(lv / (mu * nv))
            else:
                demand.append(-_FU_LIFT_OFF if lv < 0 else _FU_LIFT_OFF)
        peak["raw_rear"] = max(peak["raw_rear"], abs(demand[0]))
        peak["raw_front"] = max(peak["raw_front"], abs(demand[1]))
        v0 = -self.rR * (u[4] + u[5])
        relax = cfg[_CI["relax"]]
        alpha = 1.0 - math.exp(-abs(v0) * h / relax) if relax > 0 else 1.0
        x[11] += alpha * (demand[0] - x[11])
        x[12] += alpha * (demand[1] - x[12])
        peak["fu_rear"] = max(peak["fu_rear"], abs(x[11]))
        peak["fu_front"] = max(peak["fu_front"], abs(x[12]))
        if cfg[_CI["lean_check"]] > 0.5 and out[_OI["grip_min"]] <= 0.0:
            return 1
        if cfg[_CI["friction_check"]] > 0.5:
            if abs(x[11]) > 1.0:
                return 2
            if abs(x[12]) > 1.0:
                return 3
        return 0

    # --------------------------------------------------------------- helpers
    def state_from_upright(self, v: float, roll=0.0, steer=0.0, roll_rate=0.0,
                           steer_rate=0.0, x=0.0, y=0.0, yaw=0.0) -> np.ndarray:
        """An integrated state ``x`` (13) with forward speed ``v`` of the rear contact (tyre
        lag states zero)."""
        s = np.zeros(13)
        s[0], s[1], s[2], s[3], s[6] = x, y, yaw, roll, steer
        s[8], s[10] = roll_rate, steer_rate
        if roll == 0.0 and steer == 0.0 and roll_rate == 0.0 and steer_rate == 0.0:
            # upright and straight: the nominal configuration (pitch 0 by construction of the
            # geometry) with the rear wheel rolling at v (the launch rig's every step)
            s[9] = -v / self.rR
            return s
        q = np.zeros(9)
        q[:8] = s[:8]
        self.pitch(q)
        s[4] = q[4]
        # v = -rR (u5 + u6) is affine in u6 (the constraints are linear in u)
        vals = []
        for u6 in (0.0, 1.0):
            u = np.zeros(9)
            u[3], u[5], u[6] = roll_rate, u6, steer_rate
            self.speeds(q, u)
            vals.append(-self.rR * (u[4] + u[5]))
        slope = vals[1] - vals[0]
        s[9] = (v - vals[0]) / slope
        return s


@dataclass
class ContactReport:
    """Contact forces of the last step (N); over the run, the friction use the tyres
    transmitted (lagged) and the rigid-contact demand's peak, both ``|F_lat| / (mu N)``."""

    normal_rear: float = 0.0
    normal_front: float = 0.0
    lateral_rear: float = 0.0
    lateral_front: float = 0.0
    friction_use_rear: float = 0.0
    friction_use_front: float = 0.0
    demand_peak_rear: float = 0.0
    demand_peak_front: float = 0.0


#: a wheel whose normal force is below this fraction of its upright static load has lifted
#: off; a friction limit reached there is reported as a fall by ``lean`` (the bike is going
#: over), not ``slide-out``
UNLOADED_FRACTION = 0.1


def _static_normal_loads(v: dict) -> dict:
    """Upright static normal forces of the two wheels (N) from the bodies' masses and the
    wheelbase: moments about the rear contact."""
    m = v["mR"] + v["mB"] + v["mH"] + v["mF"]
    x = (v["mB"] * v["xB"] + v["mH"] * v["xH"] + v["mF"] * v["w"]) / m
    front = m * v["g"] * x / v["w"]
    return {"n_rear": m * v["g"] - front, "n_front": front}


class WhipplePlant:
    """The Whipple bicycle with the bike's actuators, in the point-mass plant's interface.

    Parameters
    ----------
    params : BikeParams
        Actuator limits and drive model (``steer_rate_limit_rad_s``, ``steer_limit_rad``,
        ``drive_tau_s``, ``max_accel_m_s2``); the body is ``whipple``.
    dt : float
        RK4 step, s (1 ms).
    disturbance : callable or None
        ``t -> rad/s`` added to the desired steer rate (paper sign), once per step.
    whipple : str, path or dict
        The Whipple parameter set (default ``paper``).
    mu : float
        Tyre-road friction coefficient (0.7, the paper's Adams model).
    tyre_relaxation_m : float
        Lateral relaxation length of the tyres (:data:`TYRE_RELAXATION_M`); 0 checks the
        rigid-contact demand itself.
    """

    def __init__(self, params: BikeParams | None = None, dt: float = 1e-3, disturbance=None,
                 whipple="paper", mu: float = 0.7, backend: str = "auto",
                 model: WhippleModel | None = None,
                 tyre_relaxation_m: float = TYRE_RELAXATION_M):
        self.params = params if params is not None else BikeParams()
        if not dt > 0:
            raise ValueError("dt must be > 0")
        if not (math.isfinite(mu) and mu > 0):
            raise ValueError(f"mu must be > 0, got {mu}")
        if not (math.isfinite(tyre_relaxation_m) and tyre_relaxation_m >= 0):
            raise ValueError(f"tyre_relaxation_m must be >= 0, got {tyre_relaxation_m}")
        self.dt = float(dt)
        self.disturbance = disturbance
        self.model = model if model is not None else WhippleModel(whipple, backend=backend)
        self._static_normal = _static_normal_loads(self.model.values)
        self.mu = float(mu)
        self.cfg = WhippleModel.config(
            steer_mode=1, drive_mode=1, mu=mu, drive_tau=self.params.drive_tau_s,
            max_accel=self.params.max_accel_m_s2, steer_limit=self.params.steer_limit_rad,
            rate_limit=self.params.steer_rate_limit_rad_s, friction_check=1, lean_check=1,
            relax=tyre_relaxation_m)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, state=None, t: float = 0.0) -> np.ndarray:
        """Set the state (paper conventions, 8 values) and time; clear falls and counters."""
        if state is None:
            arr = np.zeros(8)
        else:
            arr = np.asarray(state, dtype=float).reshape(-1)
            if arr.shape != (8,):
                raise ValueError(f"state must have 8 elements, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError("state must be finite")
        x, y, psi, v, phi, phid, dl, dld = (float(a) for a in arr)
        self._x = self.model.state_from_upright(v, roll=-phi, steer=-dl, roll_rate=-phid,
                                                steer_rate=-dld, x=x, y=-y, yaw=-psi)
        self.t = float(t)
        self._t0 = self.t
        self._count = 0
        self.fallen = False
        self.fall_reason = None
        self.v_dot = 0.0
        self.distance = 0.0
        self.last_input = 0.0
        self.contact = ContactReport()
        self.steer_torque = 0.0
        self.drive_torque = 0.0
        self._yaw_acc = 0.0
        self.phi_ddot = 0.0
        self._v = v
        self._u = np.zeros(9)
        self._evaluate()
        return self.state

    def _evaluate(self) -> None:
        out, u = self.model.advance(self._x, self.cfg, 0, self.dt)
        self._absorb(out, u, 0)

    @property
    def state(self) -> np.ndarray:
        """``[x, y, psi, v, phi, phi_dot, delta, delta_dot]`` (paper conventions)."""
        s = self._x
        return np.array([s[0], -s[1], -s[2], self._v, -s[3], -s[8], -s[6], -s[10]])

    @state.setter
    def state(self, value) -> None:
        self.reset(value, self.t)

    @property
    def pitch(self) -> float:
        """Rear frame pitch from the nominal configuration, rad (benchmark sign)."""
        return float(self._x[4])

    @property
    def wheel_rates(self) -> tuple[float, float]:
        """Rear and front wheel angular rates relative to their frames, rad/s (> 0 forward)."""
        return -float(self._x[9]), -float(self._u[7])

    @property
    def psi_rates(self) -> tuple[float, float]:
        """Yaw rate and yaw acceleration of the rear frame (ENU, counter-clockwise > 0): what
        the IMU's kinematics take from the multibody state (:mod:`bike_model.sensors`)."""
        return -float(self._u[2]), -float(self._yaw_acc)

    @property
    def friction_use(self) -> dict:
        """Max ``|F_lat| / (mu N)`` per wheel since the last reset."""
        return {"rear": self.contact.friction_use_rear, "front": self.contact.friction_use_front}

    # --------------------------------------------------------------- dynamics
    def _absorb(self, out, u, steps) -> None:
        o = dict(zip(OUT, out, strict=True))
        self._u = u
        self._v = -self.model.rR * (u[4] + u[5])
        c = self.contact
        c.normal_rear, c.normal_front = o["n_rear"], o["n_front"]
        c.lateral_rear, c.lateral_front = o["lat_rear"], o["lat_front"]
        c.friction_use_rear = max(c.friction_use_rear, o["fu_rear"])
        c.friction_use_front = max(c.friction_use_front, o["fu_front"])
        c.demand_peak_rear = max(c.demand_peak_rear, o["raw_rear"])
        c.demand_peak_front = max(c.demand_peak_front, o["raw_front"])
        self.steer_torque = -o["steer_torque"]
        self.drive_torque = -o["drive_torque"]
        self.v_dot = o["v_dot"]
        self._yaw_acc = o["yaw_acc"]
        self.phi_ddot = -o["roll_acc"]
        self.distance += o["distance"]
        if steps:
            self.last_input = -o["input"]
        status = int(o["status"])
        if status:
            self.fallen = True
            self.fall_reason = FALL_REASONS.get(status, "numerical")
            wheel = {2: "n_rear", 3: "n_front"}.get(status)
            if wheel and o[wheel] < UNLOADED_FRACTION * self._static_normal[wheel]:
                # the wheel's normal force has all but vanished: it lifts off because the bike
                # is falling over, not because the tyre slides under load
                self.fall_reason = "lean"

    def _run(self, steer_rate_cmd: float, speed_cmd: float, n: int, h: float) -> None:
        if self.fallen or n <= 0:
            self._tick(n, h)
            return
        cfg = self.cfg
        cfg[_CI["steer_cmd"]] = -float(steer_rate_cmd)
        cfg[_CI["v_cmd"]] = float(speed_cmd)
        dist = None
        if self.disturbance is not None:
            dist = np.array([-self.disturbance(self._time_at(k, h)) for k in range(n)])
        out, u = self.model.advance(self._x, cfg, n, h, dist)
        done = int(out[0])
        self._absorb(out, u, done)
        self._tick(n, h)
        if self.fallen:
            self.v_dot = 0.0

    def _time_at(self, k: int, h: float) -> float:
        if h == self.dt:
            return self._t0 + (self._count + k) * h
        return self.t + k * h

    def _tick(self, n: int, h: float) -> None:
        if n <= 0:
            return
        if h == self.dt:
            self._count += n
            self.t = self._t0 + self._count * h
        else:
            self.t += n * h
            self._t0 = self.t
            self._count = 0

    def step(self, steer_rate_cmd: float, speed_cmd: float, dt: float | None = None):
        """One RK4 step (default ``dt``); returns the new state."""
        self._run(steer_rate_cmd, speed_cmd, 1, self.dt if dt is None else float(dt))
        return self.state

    def advance(self, steer_rate_cmd: float, speed_cmd: float, duration: float):
        """``round(duration / dt)`` steps with held inputs; returns the state."""
        n = int(round(float(duration) / self.dt))
        self._run(steer_rate_cmd, speed_cmd, n, self.dt)
        return self.state
