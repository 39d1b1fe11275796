"""The Carvallo-Whipple bicycle as a plant: dynamics, tyres, the steer actuator, falls.

The equations come from :mod:`bike_model.whipple_derive` (Kane's method, nine coordinates;
the velocities of the two contact points as material points of the wheels, ``A(q) u``)
through the generated code of :mod:`bike_model.whipple_codegen`. At every evaluation, from
the state ``x`` (:data:`X_LAYOUT`: ``q1..q8``, the nine speeds, two tyre states, the steer
motor's integrator, two slide distances; benchmark axes, z down):

1. the pitch ``q5`` solves the holonomic constraint ``h(q4, q5, q7) = 0`` (Newton);
2. the dependent speeds solve the constraints: all six contact-velocity rows for rigid tyres
   (independent: roll, rear wheel and steer rates), only the two vertical rows for slipping
   tyres (dependent: the pitch rate and the rear contact's vertical speed);
3. the accelerations, the constraint forces and the actuator torques solve one linear system
   (``csrc/whipple_rt.c`` writes it out): ``M du = f + G^T lambda + Q``, the differentiated
   constraints and one row per actuator (a torque, or a servo whose torque is unknown).

Tyres (:data:`TYRE_MODELS`, ``tyre`` of :class:`WhipplePlant`):

* ``adams`` (default): the paper's Adams contact (Sec. V-A): Coulomb friction against the
  contact point's slip velocity ``v``, ``F = -mu(|v|) N v/|v|`` (lateral and longitudinal,
  a friction circle), ``mu_s = mu_d = mu``, regularised below the stiction transition velocity
  0.2 m/s (``mu(s) = mu (1.5 s/vs - 0.5 (s/vs)^3)``) and stepped to ``mu_d`` up to the
  friction transition velocity 1 m/s, as Adams' STEP does. Rolling at 5 m/s its slope is a
  normalised cornering stiffness ``1.5 mu v / vs`` = 26/rad, near the bicycle tyres measured.
* ``magic``: the lateral force a magic formula of the relaxed slip angle and the camber,
  ``F_y/N = -mu sin(C atan(B a - E (B a - atan(B a))))`` with ``a = alpha' - (C_g/C_a) gamma``
  (camber as an equivalent slip angle), ``d alpha'/dt = (V/sigma)(alpha - alpha')``; the
  longitudinal force as ``adams``; the sum limited to ``mu N``. Coefficients from VTI rapport
  952 (Wallqvist et al. 2017, a bicycle tyre on asphalt): normalised cornering stiffness
  0.3 /deg (``C_a/N = 17.2 /rad = B C mu``), camber stiffness 0.01 /deg (0.573 /rad),
  relaxation length 0.2-0.3 m (0.25); shape factor ``C = 1.3`` and ``E = 0`` (Pacejka 2006's
  typical side-force values; the report gives no shape).
* ``rigid``: rolling without slip, the lateral demand checked against ``mu N`` through a lag
  over :data:`TYRE_RELAXATION_M` (``slide-out`` when it exceeds 1); kept for the benchmark
  checks (Meijaard, Basu-Mandal, energy).

Steer (:data:`STEER_MODELS`): ``motor`` (default), the steer motor as the bike has it: a PI
velocity loop ``T = Kp e + Ki int(e)``, ``e`` the desired steer rate (plus the Sec. V-A
disturbance) minus the steer rate, ``Kp = -A I_s`` with ``A = -100`` (Eq. 11) and ``I_s`` the
front assembly's inertia about the steer axis, so that its small-signal response on the stand
is Eq. 11; the integrator's corner :data:`MOTOR_INTEGRAL_CORNER` takes out the friction's
steady error; the torque saturates at the bike file's ``steer_torque_max`` (conditional
anti-windup) and acts on the fork against Coulomb (``steer_coulomb``, regularised over
:data:`COULOMB_VELOCITY`) and viscous (``steer_viscous``) friction. ``ideal``: Eq. 11 imposed
on the steer axis whatever torque it takes, as the paper's Adams model did ("general point
motion"). The drive is a speed servo on the rear wheel (``v' = clip((v_cmd - v)/tau, +-a)``,
``v`` the rim speed).

Falls: ``lean`` when a frame point reaches the ground (a handlebar grip,
:data:`GRIP_HALF_WIDTH_M` from the steer axis at the height of the rear frame's centre of mass,
or a pedal, the bike file's ``pedal_*``); ``slide-out`` when a slipping contact has slid
:data:`SLIDE_LIMIT_M` from its rolling path since it last gripped (rigid: the lagged demand
above 1). A slipping tyre whose normal force vanishes for a moment (a steer-acceleration
spike unloads the front wheel) transmits no friction meanwhile; that alone is no fall. Each
advance reports per wheel the peak friction use ``|F|/(mu N)``, the steps spent saturated and
the longest slide, and the steer motor's peak torque and saturated steps.

IMU: the rear frame's angular velocity and the specific force at the bike file's
``imu_x, imu_y, imu_z`` from the multibody kinematics (``wh_imu``), in the rear frame's axes.

Conventions towards the rest of the stack: :attr:`WhipplePlant.state` is the point-mass
plant's vector ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]`` in its conventions (ENU,
``phi > 0`` leans left, ``delta > 0`` steers left, :mod:`bike_model.plant`), so
``x = q1, y = -q2, psi = -q3, phi = -q4, delta = -q7``; ``v`` is the rear contact point's speed
over the ground along the heading (the rim speed ``-rR (u5 + u6)`` with rigid tyres).

Back ends: the compiled C library (rides), or the generated Python code (the reference the
tests compare the C code with, and the fallback without a compiler, about 1000x slower; with
``cmath`` it also carries complex numbers for complex-step linearisation,
:mod:`bike_model.whipple_linear`).
"""

from __future__ import annotations

import cmath
import ctypes
import math
from dataclasses import dataclass, field

import numpy as np

from .params import BikeParams
from .whipple_codegen import ensure_built
from .whipple_derive import GRIP_HALF_WIDTH_M, PARAM_NAMES
from .whipple_params import as_array, resolve

__all__ = ["WhippleModel", "WhipplePlant", "WhippleError", "CFG", "OUT", "FALL_REASONS",
           "TYRE_RELAXATION_M", "TYRE_MODELS", "STEER_MODELS", "SLIDE_LIMIT_M",
           "GRIP_HALF_WIDTH_M", "PARAM_NAMES", "X_LAYOUT", "NX", "tyre_config",
           "check_tyre", "check_steer", "steer_inertia"]

CFG = ("steer_mode", "drive_mode", "roll_torque", "steer_torque", "drive_torque", "steer_cmd",
       "motor_a", "motor_b", "v_cmd", "drive_tau", "max_accel", "mu", "steer_limit",
       "rate_limit", "friction_check", "lean_check", "relax",
       "contact", "mu_d", "v_stiction", "v_friction",
       "mf_b", "mf_c", "mf_e", "mf_camber", "mf_sigma", "mf_veps",
       "motor_kp", "motor_ki", "torque_max", "coulomb", "viscous", "coulomb_vel",
       "imu_x", "imu_y", "imu_z", "pedal_x", "pedal_y", "pedal_z", "roll_hold", "slide_limit")
OUT = ("steps", "status", "fu_rear", "fu_front", "n_rear", "n_front", "lat_rear", "lat_front",
       "long_rear", "long_front", "steer_torque", "drive_torque", "distance", "input", "v_dot",
       "grip_min", "raw_rear", "raw_front", "yaw_acc", "roll_acc", "motor_torque",
       "motor_peak", "motor_sat_steps", "sat_rear_steps", "sat_front_steps",
       "slide_rear_max", "slide_front_max", "slip_rear", "slip_front",
       "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z", "frame_min")
_CI = {k: i for i, k in enumerate(CFG)}
_OI = {k: i for i, k in enumerate(OUT)}
#: the state vector's parts (slices of ``x``)
X_LAYOUT = {"q": slice(0, 8), "u": slice(8, 17), "tyre": slice(17, 19), "motor": 19,
            "motor_ref": 20, "slide": slice(21, 23)}
NX = 23
_NI = 21
_XU, _XT, _XM, _XR, _XS = 8, 17, 19, 20, 21
#: status codes of an advance -> fall reason
FALL_REASONS = {1: "lean", 2: "slide-out", 3: "slide-out", 4: "numerical"}
_FU_LIFT_OFF = 1.0e3
#: Lateral relaxation length of the rigid tyres' friction check, m (VTI Rapport 952 (2017)
#: estimates 0.2-0.3 m for a bicycle tyre and reports the one earlier measurement 2-3 times
#: lower; the lower figure is used: the stricter check).
TYRE_RELAXATION_M = 0.1
TYRE_MODELS = ("adams", "magic", "rigid")
STEER_MODELS = ("motor", "ideal")
_CONTACT = {"rigid": 0, "adams": 1, "magic": 2}
#: a slipping contact that slid this far since it last gripped has slid out, m
SLIDE_LIMIT_M = 0.5
#: Adams' transition velocities of the paper's contact (Sec. V-A), m/s
ADAMS_V_STICTION = 0.2
ADAMS_V_FRICTION = 1.0
#: magic formula (VTI rapport 952; shape C and curvature E: Pacejka 2006)
MAGIC_CORNERING = 0.3 * 180.0 / math.pi      # C_alpha / N, 1/rad
MAGIC_CAMBER = 0.01 * 180.0 / math.pi        # C_gamma / N, 1/rad
MAGIC_C = 1.3
MAGIC_E = 0.0
MAGIC_SIGMA_M = 0.25
#: added to the forward speed in the slip angle and the relaxation rate, m/s (a standing tyre)
MAGIC_V_EPS = 0.1
#: the steer motor's velocity-loop integral corner, rad/s (Ki = Kp * this): well below the
#: 100 rad/s of Eq. 11, so that the small-signal response stays first order
MOTOR_INTEGRAL_CORNER = 20.0
#: the steer motor's velocity-loop bandwidth, rad/s (Kp = this * I_s): five times Eq. 11's
#: 100 rad/s, which is the reference filter in front of it
MOTOR_VELOCITY_BANDWIDTH = 500.0
#: regularisation of the steer's Coulomb friction, rad/s (tanh(delta_dot / this))
COULOMB_VELOCITY = 0.01
_DEP_RIGID = (0, 1, 2, 4, 7, 8)
_IND_RIGID = (3, 5, 6)
_SLIP_ROWS = (2, 5)
_DEP_SLIP = (8, 4)


class WhippleError(RuntimeError):
    """The model cannot be evaluated (e.g. no pitch solves the contact constraint)."""


def check_tyre(name: str) -> str:
    """``name`` if it is a tyre model, else a one-line ValueError naming the choices."""
    if name not in TYRE_MODELS:
        raise ValueError(f"unknown tyre model '{name}' (choices: {', '.join(TYRE_MODELS)})")
    return name


def check_steer(name: str) -> str:
    """``name`` if it is a steer model, else a one-line ValueError naming the choices."""
    if name not in STEER_MODELS:
        raise ValueError(f"unknown steer model '{name}' (choices: {', '.join(STEER_MODELS)})")
    return name


def tyre_config(tyre: str, mu: float, **stiff) -> dict:
    """The configuration entries of a tyre model at friction ``mu``. ``stiff`` overrides
    (``v_stiction``, ``mf_b``, ``mf_sigma``, ...) make a stiffer tyre for the checks."""
    check_tyre(tyre)
    mf_c = MAGIC_C
    d = {"contact": _CONTACT[tyre], "mu": mu, "mu_d": mu, "v_stiction": ADAMS_V_STICTION,
         "v_friction": ADAMS_V_FRICTION, "mf_b": MAGIC_CORNERING / (mf_c * mu), "mf_c": mf_c,
         "mf_e": MAGIC_E, "mf_camber": MAGIC_CAMBER, "mf_sigma": MAGIC_SIGMA_M,
         "mf_veps": MAGIC_V_EPS, "slide_limit": SLIDE_LIMIT_M}
    d.update(stiff)
    return d


def _namespace(mod) -> dict:
    return {"sin": mod.sin, "cos": mod.cos, "sqrt": mod.sqrt, "tan": mod.tan, "pow": pow}


_LOADED: dict = {}


def _load_python(path, mod) -> dict:
    """The generated Python functions on ``mod``'s math (``math`` or ``cmath``), compiled
    once per process (the file is large: 0.2 s to compile)."""
    key = (str(path), mod.__name__)
    ns = _LOADED.get(key)
    if ns is None:
        ns = _LOADED[key] = _namespace(mod)
        exec(compile(path.read_text(), str(path), "exec"), ns)  # noqa: S102 - generated code
    return ns


class _Lib:
    """The compiled back end (ctypes)."""

    def __init__(self, path):
        lib = ctypes.CDLL(str(path))
        dp = ctypes.POINTER(ctypes.c_double)
        # the advance takes raw addresses (an array's .ctypes.data): data_as() per argument
        # cost more than a whole 10-step call of the plant
        vp = ctypes.c_void_p
        lib.wh_advance.argtypes = [vp, vp, vp, ctypes.c_int, ctypes.c_double, vp, vp, vp]
        lib.wh_advance.restype = ctypes.c_int
        lib.wh_eval_state.argtypes = [dp, dp, dp, dp, dp, dp, dp, dp]
        lib.wh_eval_state.restype = ctypes.c_int
        if (lib.wh_cfg_n() != len(CFG) or lib.wh_out_n() != len(OUT)
                or lib.wh_x_n() != NX):
            raise WhippleError("the compiled Whipple library does not match this module")
        self.lib = lib


def _re(v) -> float:
    return v.real if isinstance(v, complex) else float(v)


def _abs(v):
    """|v| that carries a complex step (analytic away from 0)."""
    return -v if _re(v) < 0 else v


def _clip(v, lim):
    if _re(v) > _re(lim):
        return lim
    if _re(v) < -_re(lim):
        return -lim
    return v


def _step3(x, x0, h0, x1, h1):
    if _re(x) <= _re(x0):
        return h0
    if _re(x) >= _re(x1):
        return h1
    d = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * d * d * (3.0 - 2.0 * d)


@dataclass
class _Info:
    """What one evaluation knows besides the accelerations (rear 0, front 1)."""

    n: list = field(default_factory=lambda: [0.0, 0.0])
    lat: list = field(default_factory=lambda: [0.0, 0.0])
    lon: list = field(default_factory=lambda: [0.0, 0.0])
    use: list = field(default_factory=lambda: [0.0, 0.0])
    slip: list = field(default_factory=lambda: [0.0, 0.0])
    sat: list = field(default_factory=lambda: [0, 0])
    lift: int = 0
    motor: float = 0.0
    motor_sat: int = 0
    grip_min: float = 0.0
    frame_min: float = 0.0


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
        torques, Eq. 11 motor constants, rigid tyres with mu 0.7 (:func:`tyre_config` for the
        others), no fall checks, tyre relaxation length :data:`TYRE_RELAXATION_M`, the IMU at
        the rear contact, pedals out of reach."""
        base = {"steer_mode": 0.0, "drive_mode": 0.0, "motor_a": -100.0, "motor_b": 100.0,
                "drive_tau": 0.5, "max_accel": 1.5, "steer_limit": math.pi,
                "rate_limit": 1e9, "friction_check": 0.0, "lean_check": 0.0,
                "relax": TYRE_RELAXATION_M, "torque_max": 1e9, "coulomb_vel": COULOMB_VELOCITY,
                "pedal_y": 1.0, "pedal_z": -10.0}
        base.update(tyre_config("rigid", 0.7))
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

    def speeds(self, q, u, gen=None, contact: int = 0) -> np.ndarray:
        """Fill the dependent speeds of ``u`` (``contact`` 0: rigid, all six rows; else the two
        vertical rows); return ``A`` (6x9)."""
        g = gen if gen is not None else self._py
        dt = np.result_type(q.dtype, u.dtype)
        a = np.zeros(54, dtype=dt)
        g["wh_A"](self.p, q, a)
        a = a.reshape(6, 9)
        rows = list(range(6)) if contact == 0 else list(_SLIP_ROWS)
        dep = list(_DEP_RIGID if contact == 0 else _DEP_SLIP)
        ind = [j for j in range(9) if j not in dep]
        rhs = -a[np.ix_(rows, ind)] @ u[ind]
        u[dep] = np.linalg.solve(a[np.ix_(rows, dep)], rhs)
        return a

    def _tyres(self, cfg, q, u, a, aux, x, info):
        """Coefficients ``c`` (F_h / N per wheel, N's x, y) and the relaxed slip angles'
        rates, as ``slip_tyres`` in C."""
        C = lambda k: cfg[_CI[k]]  # noqa: E731
        magic = int(_re(C("contact"))) == 2
        m = cmath if isinstance(q[2], complex) else math
        speed = _abs(u[0] * m.cos(q[2]) + u[1] * m.sin(q[2]))
        c = [0.0] * 4
        dtyre = [0.0, 0.0]
        for k in range(2):
            vx = a[3 * k] @ u
            vy = a[3 * k + 1] @ u
            s2 = vx * vx + vy * vy
            s = cmath.sqrt(s2) if isinstance(s2, complex) else math.sqrt(s2)
            lx, ly, tx, ty, camber = _wheel_axes(q, aux, k)
            info.slip[k] = _re(s)
            if not magic:
                g = self._coulomb_gain(cfg, s, s2)
                cx, cy = -g * vx, -g * vy
                info.sat[k] = int(_re(s) >= _re(C("v_stiction")))
            else:
                v_lat, v_lon = vx * tx + vy * ty, vx * lx + vy * ly
                vref = speed + C("mf_veps")
                alpha = _atan(v_lat / vref)
                dtyre[k] = vref / C("mf_sigma") * (alpha - x[_XT + k])
                kcam = C("mf_camber") / (C("mf_b") * C("mf_c") * C("mu"))
                ae = x[_XT + k] - kcam * camber
                ba = C("mf_b") * ae
                arg = C("mf_c") * _atan(ba - C("mf_e") * (ba - _atan(ba)))
                sat = int(abs(_re(arg)) >= 0.5 * math.pi)
                f_lat = -C("mu") * _sin(arg)
                f_lon = -self._coulomb_gain(cfg, _abs(v_lon), v_lon * v_lon) * v_lon
                fn2 = f_lat * f_lat + f_lon * f_lon
                fn = cmath.sqrt(fn2) if isinstance(fn2, complex) else math.sqrt(fn2)
                if _re(fn) > _re(C("mu")):
                    f_lat, f_lon = f_lat * C("mu") / fn, f_lon * C("mu") / fn
                    sat = 1
                cx, cy = f_lat * tx + f_lon * lx, f_lat * ty + f_lon * ly
                info.sat[k] = sat
            c[2 * k], c[2 * k + 1] = cx, cy
            info.use[k] = math.hypot(_re(cx), _re(cy)) / _re(C("mu"))
        return c, dtyre

    @staticmethod
    def _coulomb_gain(cfg, s, s2):
        mus, mud = cfg[_CI["mu"]], cfg[_CI["mu_d"]]
        vs, vt = cfg[_CI["v_stiction"]], cfg[_CI["v_friction"]]
        if _re(s) < _re(vs):
            return mus * (1.5 / vs - 0.5 * s2 / (vs * vs * vs))
        return _step3(s, vs, mus, vt if _re(vt) > _re(vs) else vs, mud) / s

    @staticmethod
    def _motor(cfg, u7, x, info):
        C = lambda k: cfg[_CI[k]]  # noqa: E731
        integ = x[_XM]
        dref = C("motor_a") * x[_XR] + C("motor_b") * C("steer_cmd")
        e = x[_XR] - u7
        loop = C("motor_kp") * e + integ
        tm = _clip(loop, C("torque_max"))
        info.motor_sat = int(abs(_re(loop)) > _re(C("torque_max")))
        info.motor = _re(tm)
        dint = 0.0 if (info.motor_sat and _re(e) * _re(loop) > 0.0) else C("motor_ki") * e
        wc = C("coulomb_vel") if _re(C("coulomb_vel")) > 0 else 1e-3
        th = cmath.tanh(u7 / wc) if isinstance(u7, complex) else math.tanh(u7 / wc)
        return tm - C("viscous") * u7 - C("coulomb") * th, dint, dref

    def _kkt(self, cfg, q, u, a, c, steer_torque, gen):
        """The unknowns ``z`` (du/dt, multipliers, drive and steer torques)."""
        dt = np.result_type(q.dtype, u.dtype, cfg.dtype)
        m = np.zeros(81, dtype=dt)
        f = np.zeros(9, dtype=dt)
        b = np.zeros(6, dtype=dt)
        gen["wh_dyn"](self.p, q, u, m, f, b)
        m = m.reshape(9, 9)
        rigid = c is None
        rows = list(range(6)) if rigid else list(_SLIP_ROWS)
        nc = len(rows)
        n = 9 + nc + 2
        idr, ist = 9 + nc, 10 + nc
        k = np.zeros((n, n), dtype=dt)
        z = np.zeros(n, dtype=dt)
        k[:9, :9] = m
        z[:9] = f
        for j, row in enumerate(rows):
            g = a[row].copy()
            if not rigid:
                g = g - c[2 * j] * a[row - 2] - c[2 * j + 1] * a[row - 1]
            k[:9, 9 + j] = -g
            k[9 + j, :9] = a[row]
            z[9 + j] = -b[row]
        k[5, idr] = -1.0
        k[6, ist] = -1.0
        z[3] += cfg[_CI["roll_torque"]]
        if _re(cfg[_CI["roll_hold"]]) > 0.5:
            w = 100.0
            z[3] -= m[3, 3] * (w * w * q[3] + 2.0 * w * u[3])
        if _re(cfg[_CI["drive_mode"]]) > 0.5:
            k[idr, 4] = k[idr, 5] = self.rR
            v = -self.rR * (u[4] + u[5])
            z[idr] = -_clip((cfg[_CI["v_cmd"]] - v) / cfg[_CI["drive_tau"]],
                            cfg[_CI["max_accel"]])
        else:
            k[idr, idr] = 1.0
            z[idr] = cfg[_CI["drive_torque"]]
        if int(_re(cfg[_CI["steer_mode"]])) == 1:
            k[ist, 6] = 1.0
            z[ist] = cfg[_CI["motor_a"]] * u[6] + cfg[_CI["motor_b"]] * cfg[_CI["steer_cmd"]]
        else:
            k[ist, ist] = 1.0
            z[ist] = steer_torque
        return np.linalg.solve(k, z)

    def evaluate(self, x, cfg, complex_: bool = False, info: _Info | None = None):
        """Reference evaluation at the state ``x`` (:data:`X_LAYOUT`): ``(q, u, z, dx)``,
        ``dx`` the rates of the first 20 entries (those of the dependent speeds 0)."""
        g = self._gen(complex_)
        dt = complex if complex_ else float
        x = np.asarray(x, dtype=dt)
        cfg = np.asarray(cfg, dtype=dt)
        info = info if info is not None else _Info()
        contact = int(_re(cfg[_CI["contact"]]))
        q = np.zeros(9, dtype=dt)
        q[:8] = x[:8]
        self.pitch(q, g)
        u = np.array(x[_XU:_XU + 9], dtype=dt)
        a = self.speeds(q, u, g, contact)
        aux = np.zeros(13, dtype=dt)
        g["wh_aux"](self.p, q, aux)
        self._frame_heights(cfg, aux, info)
        mode = int(_re(cfg[_CI["steer_mode"]]))
        steer_torque, dint, dref = cfg[_CI["steer_torque"]], 0.0, 0.0
        if mode == 2:
            steer_torque, dint, dref = self._motor(cfg, u[6], x, info)
        dtyre = [0.0, 0.0]
        if contact == 0:
            z = self._kkt(cfg, q, u, a, None, steer_torque, g)
            self._rigid_split(cfg, q, aux, z, info)
        else:
            c, dtyre = self._tyres(cfg, q, u, a, aux, x, info)
            z = self._kkt(cfg, q, u, a, c, steer_torque, g)
            again = False
            for k in range(2):
                if not _re(-z[9 + k]) > 0.0:
                    info.lift = 1
                    if _re(c[2 * k]) != 0.0 or _re(c[2 * k + 1]) != 0.0:
                        again = True
                    c[2 * k] = c[2 * k + 1] = 0.0
            if again:
                z = self._kkt(cfg, q, u, a, c, steer_torque, g)
            for k in range(2):
                lx, ly, tx, ty, _ = _wheel_axes(q, aux, k)
                nk = -z[9 + k]
                info.n[k] = _re(nk)
                info.lat[k] = _re(nk * (tx * c[2 * k] + ty * c[2 * k + 1]))
                info.lon[k] = _re(nk * (lx * c[2 * k] + ly * c[2 * k + 1]))
        if mode == 1:
            info.motor = _re(z[-1])
        dx = np.zeros(_NI, dtype=dt)
        dx[:8] = u[:8]
        if contact == 0:
            for j in _IND_RIGID:
                dx[_XU + j] = z[j]
        else:
            for j in range(9):
                if j not in _DEP_SLIP:
                    dx[_XU + j] = z[j]
            dx[_XT], dx[_XT + 1] = dtyre
        dx[_XM] = dint if mode == 2 else 0.0
        dx[_XR] = dref if mode == 2 else 0.0
        return q, u, z, dx

    def _frame_heights(self, cfg, aux, info) -> None:
        info.grip_min = min(_re(aux[0]), _re(aux[1]))
        m = info.grip_min
        for side in (-1.0, 1.0):
            zc = (-aux[12] + cfg[_CI["pedal_x"]] * aux[9] + side * cfg[_CI["pedal_y"]] * aux[10]
                  + (cfg[_CI["pedal_z"]] + self.rR) * aux[11])
            m = min(m, -_re(zc))
        info.frame_min = m

    @staticmethod
    def _rigid_split(cfg, q, aux, z, info) -> None:
        mu = _re(cfg[_CI["mu"]])
        for k in range(2):
            lx, ly, tx, ty, _ = _wheel_axes(q, aux, k)
            fk = z[9 + 3 * k: 12 + 3 * k]
            info.n[k] = _re(-fk[2])
            info.lat[k] = _re(tx * fk[0] + ty * fk[1])
            info.lon[k] = _re(lx * fk[0] + ly * fk[1])
            n = info.n[k]
            info.use[k] = (info.lat[k] / (mu * n) if n > 0
                           else (-_FU_LIFT_OFF if info.lat[k] < 0 else _FU_LIFT_OFF))

    def aux(self, q) -> np.ndarray:
        """Grip heights (2), front axle E.y in N (3), front contact - rear contact (3), V,
        the rear frame axes' N.z components (3), the rear wheel centre's height."""
        out = np.zeros(13)
        self._py["wh_aux"](self.p, np.asarray(q, dtype=float), out)
        return out

    def imu(self, r, q, u, du) -> np.ndarray:
        """The rear frame's angular velocity and the specific force at ``r`` (rear frame axes,
        benchmark orientation: x forward, y right, z down)."""
        out = np.zeros(6)
        self._py["wh_imu"](self.p, np.asarray(r, dtype=float), np.asarray(q, dtype=float),
                           np.asarray(u, dtype=float), np.asarray(du, dtype=float), out)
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

    def mass_matrix(self, q) -> np.ndarray:
        """Kane's unconstrained mass matrix ``M(q)`` (9 x 9)."""
        m = np.zeros(81)
        self._py["wh_dyn"](self.p, np.asarray(q, dtype=float), np.zeros(9), m, np.zeros(9),
                           np.zeros(6))
        return m.reshape(9, 9)

    # ------------------------------------------------------------ integration
    def advance(self, x: np.ndarray, cfg: np.ndarray, n: int, h: float, dist=None,
                out: np.ndarray | None = None, u: np.ndarray | None = None):
        """Advance ``x`` in place by ``n`` RK4 steps; return ``(out, u)`` (:data:`OUT`).
        ``x``, ``cfg`` (and ``dist``) must be C-contiguous float arrays; ``out`` and ``u``
        may be given (reused buffers)."""
        out = np.zeros(len(OUT)) if out is None else out
        u = np.zeros(9) if u is None else u
        if self.lib is not None:
            d = None if dist is None else np.ascontiguousarray(dist, dtype=float)
            self.lib.wh_advance(self.p.ctypes.data, cfg.ctypes.data, x.ctypes.data, int(n),
                                float(h), None if d is None else d.ctypes.data,
                                out.ctypes.data, u.ctypes.data)
            return out, u
        return self._advance_py(x, cfg, n, h, dist, out)

    def _advance_py(self, x, cfg, n, h, dist, out):
        """The same steps as ``wh_advance`` in C (fallback back end)."""
        C = lambda k: cfg[_CI[k]]  # noqa: E731
        cmd = C("steer_cmd")
        lim = C("rate_limit")
        contact = int(C("contact"))
        fu, raw, slide_max, sat_steps = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
        motor_peak, motor_sat_steps, distance, status = 0.0, 0.0, 0.0, 0
        inp = _clip(cmd, lim)
        u = np.zeros(9)
        last = None
        i = 0
        for i in range(n + 1):  # noqa: B007 - i is the step count after the loop
            cin = _clip(cmd + (dist[i] if dist is not None and i < n else 0.0), lim)
            if i < n:
                inp = cin
            cfg[_CI["steer_cmd"]] = cin
            info = _Info()
            try:
                q, u, z, k1 = self.evaluate(x, cfg, info=info)
            except (WhippleError, np.linalg.LinAlgError):
                status = 4
                break
            last = (q, u, z, info)
            x[4] = q[4]
            x[_XU:_XU + 9] = u
            if i == n:
                break
            for k in range(2):
                if contact == 0:
                    d = info.use[k]
                    raw[k] = max(raw[k], abs(d))
                    v0 = -self.rR * (u[4] + u[5])
                    relax = C("relax")
                    alpha = 1.0 - math.exp(-abs(v0) * h / relax) if relax > 0 else 1.0
                    x[_XT + k] += alpha * (d - x[_XT + k])
                    fu[k] = max(fu[k], abs(x[_XT + k]))
                else:
                    fu[k] = max(fu[k], info.use[k])
                    raw[k] = max(raw[k], info.use[k])
                    if info.sat[k]:
                        sat_steps[k] += 1.0
                        x[_XS + k] += info.slip[k] * h
                    else:
                        x[_XS + k] = 0.0
                    slide_max[k] = max(slide_max[k], x[_XS + k])
            motor_peak = max(motor_peak, abs(info.motor))
            motor_sat_steps += info.motor_sat
            if C("lean_check") > 0.5 and info.frame_min <= 0.0:
                status = 1
                break
            if C("friction_check") > 0.5:
                if contact == 0:
                    over = [abs(x[_XT]) > 1.0, abs(x[_XT + 1]) > 1.0]
                else:
                    over = [x[_XS] > C("slide_limit"), x[_XS + 1] > C("slide_limit")]
                if over[0] or over[1]:
                    status = 2 if over[0] else 3
                    break
            v1 = -self.rR * (u[4] + u[5])
            ks, vs = [k1], [v1]
            try:
                for frac in (0.5, 0.5, 1.0):
                    xs = x.copy()
                    xs[:_NI] = x[:_NI] + frac * h * ks[-1]
                    _, uu, _, kk = self.evaluate(xs, cfg)
                    ks.append(kk)
                    vs.append(-self.rR * (uu[4] + uu[5]))
            except (WhippleError, np.linalg.LinAlgError):
                status = 4
                break
            x[:_NI] += h / 6.0 * (ks[0] + 2.0 * (ks[1] + ks[2]) + ks[3])
            distance += h / 6.0 * (vs[0] + 2.0 * (vs[1] + vs[2]) + vs[3])
            sl = C("steer_limit")
            if x[6] > sl:
                x[6] = sl
                x[_XU + 6] = min(x[_XU + 6], 0.0)
            elif x[6] < -sl:
                x[6] = -sl
                x[_XU + 6] = max(x[_XU + 6], 0.0)
        cfg[_CI["steer_cmd"]] = cmd
        if last is not None:
            q, u_l, z, info = last
            nz = len(z)
            out[_OI["gyro_x"]:_OI["gyro_x"] + 6] = self.imu(
                [C("imu_x"), C("imu_y"), C("imu_z")], q, u_l, z[:9])
            out[_OI["n_rear"]], out[_OI["n_front"]] = info.n
            out[_OI["lat_rear"]], out[_OI["lat_front"]] = info.lat
            out[_OI["long_rear"]], out[_OI["long_front"]] = info.lon
            out[_OI["steer_torque"]] = z[nz - 1]
            out[_OI["drive_torque"]] = z[nz - 2]
            out[_OI["grip_min"]] = info.grip_min
            out[_OI["frame_min"]] = info.frame_min
            out[_OI["v_dot"]] = -self.rR * (z[4] + z[5])
            out[_OI["yaw_acc"]] = z[2]
            out[_OI["roll_acc"]] = z[3]
            out[_OI["motor_torque"]] = info.motor
            out[_OI["slip_rear"]], out[_OI["slip_front"]] = info.slip
        out[_OI["steps"]] = min(i, n)
        out[_OI["status"]] = status
        out[_OI["fu_rear"]], out[_OI["fu_front"]] = fu
        out[_OI["raw_rear"]], out[_OI["raw_front"]] = raw
        out[_OI["distance"]] = distance
        out[_OI["input"]] = inp
        out[_OI["motor_peak"]] = motor_peak
        out[_OI["motor_sat_steps"]] = motor_sat_steps
        out[_OI["sat_rear_steps"]], out[_OI["sat_front_steps"]] = sat_steps
        out[_OI["slide_rear_max"]], out[_OI["slide_front_max"]] = slide_max
        return out, u

    # --------------------------------------------------------------- helpers
    def state_from_upright(self, v: float, roll=0.0, steer=0.0, roll_rate=0.0,
                           steer_rate=0.0, x=0.0, y=0.0, yaw=0.0) -> np.ndarray:
        """A state (:data:`X_LAYOUT`) rolling without slip with forward speed ``v`` of the
        rear contact (tyre, motor and slide states zero); every speed consistent with the
        rigid contact, so that it starts either tyre model without a slip transient."""
        s = np.zeros(NX)
        s[0], s[1], s[2], s[3], s[6] = x, y, yaw, roll, steer
        q = np.zeros(9)
        q[:8] = s[:8]
        if not (roll == 0.0 and steer == 0.0):
            self.pitch(q)
        s[4] = q[4]
        # v = -rR (u5 + u6) is affine in u6 (the constraints are linear in u)
        sols = []
        for u6 in (0.0, 1.0):
            u = np.zeros(9)
            u[3], u[5], u[6] = roll_rate, u6, steer_rate
            self.speeds(q, u)
            sols.append(u)
        v0 = -self.rR * (sols[0][4] + sols[0][5])
        v1 = -self.rR * (sols[1][4] + sols[1][5])
        w = (v - v0) / (v1 - v0)
        s[_XU:_XU + 9] = sols[0] + w * (sols[1] - sols[0])
        s[_XR] = steer_rate   # the steer motor's reference: the steer rate it has
        return s


def _atan(v):
    return cmath.atan(v) if isinstance(v, complex) else math.atan(v)


def _sin(v):
    return cmath.sin(v) if isinstance(v, complex) else math.sin(v)


def _wheel_axes(q, aux, k):
    """Ground-plane directions of wheel ``k`` (0 rear, 1 front): longitudinal ``(lx, ly)``,
    lateral ``(tx, ty)`` (the horizontal part of the axle) and the camber (> 0 leaning right),
    as ``wheel_axes`` in C."""
    cplx = isinstance(q[2], complex) or isinstance(aux[2], complex)
    m = cmath if cplx else math
    if k == 0:
        c3, s3 = m.cos(q[2]), m.sin(q[2])
        return c3, s3, -s3, c3, q[3]
    ex, ey = aux[2], aux[3]
    nrm = m.sqrt(ex * ex + ey * ey)
    tx, ty = ex / nrm, ey / nrm
    return ty, -tx, tx, ty, m.asin(aux[4])


def steer_inertia(model: WhippleModel) -> float:
    """The front assembly's (fork, handlebar, front wheel) moment of inertia about the steer
    axis in the nominal configuration, kg m^2: the steer row's diagonal of Kane's mass matrix
    (every other coordinate held)."""
    return float(model.mass_matrix(np.zeros(9))[6, 6])


@dataclass
class ContactReport:
    """Contact forces of the last step (N); over the run, per wheel, the peak friction use
    ``|F| / (mu N)`` (rigid: the lagged lateral demand), the rigid contact's raw demand peak,
    the time spent saturated (s) and the longest slide (m) of the slipping tyres."""

    normal_rear: float = 0.0
    normal_front: float = 0.0
    lateral_rear: float = 0.0
    lateral_front: float = 0.0
    friction_use_rear: float = 0.0
    friction_use_front: float = 0.0
    demand_peak_rear: float = 0.0
    demand_peak_front: float = 0.0
    saturated_s_rear: float = 0.0
    saturated_s_front: float = 0.0
    slide_max_rear: float = 0.0
    slide_max_front: float = 0.0
    #: peak friction use per wheel since the last :meth:`WhippleModel.take_friction_window`
    window_rear: float = 0.0
    window_front: float = 0.0


#: a wheel whose normal force is below this fraction of its upright static load has lifted
#: off; a rigid tyre's friction limit reached there is reported as a fall by ``lean`` (the bike
#: is going over), not ``slide-out``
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
        The Whipple parameter set, the truth (default ``paper``); its extras give the steer
        motor's torque limit and friction, the IMU's mount and the pedals.
    mu : float
        Tyre-road friction coefficient (0.7, the paper's Adams model).
    tyre : {"adams", "magic", "rigid"}
        The contact model (:data:`TYRE_MODELS`).
    steer : {"motor", "ideal"}
        The steer actuator (:data:`STEER_MODELS`).
    tyre_relaxation_m : float
        Lateral relaxation length of the rigid tyres' friction check
        (:data:`TYRE_RELAXATION_M`); 0 checks the rigid-contact demand itself.
    """

    def __init__(self, params: BikeParams | None = None, dt: float = 1e-3, disturbance=None,
                 whipple="paper", mu: float = 0.7, backend: str = "auto",
                 model: WhippleModel | None = None,
                 tyre_relaxation_m: float = TYRE_RELAXATION_M, tyre: str = "adams",
                 steer: str = "motor"):
        self.params = params if params is not None else BikeParams()
        if not dt > 0:
            raise ValueError("dt must be > 0")
        if not (math.isfinite(mu) and mu > 0):
            raise ValueError(f"mu must be > 0, got {mu}")
        if not (math.isfinite(tyre_relaxation_m) and tyre_relaxation_m >= 0):
            raise ValueError(f"tyre_relaxation_m must be >= 0, got {tyre_relaxation_m}")
        self.tyre = check_tyre(tyre)
        self.steer = check_steer(steer)
        self.dt = float(dt)
        self.disturbance = disturbance
        self.model = model if model is not None else WhippleModel(whipple, backend=backend)
        v = self.model.values
        self._static_normal = _static_normal_loads(v)
        self.mu = float(mu)
        self.steer_inertia = steer_inertia(self.model)
        self._out = np.zeros(len(OUT))   # reused by every advance
        self._ubuf = np.zeros(9)
        kp = MOTOR_VELOCITY_BANDWIDTH * self.steer_inertia
        self.cfg = WhippleModel.config(
            steer_mode=2 if steer == "motor" else 1, drive_mode=1,
            drive_tau=self.params.drive_tau_s, max_accel=self.params.max_accel_m_s2,
            steer_limit=self.params.steer_limit_rad,
            rate_limit=self.params.steer_rate_limit_rad_s, friction_check=1, lean_check=1,
            relax=tyre_relaxation_m, motor_kp=kp, motor_ki=kp * MOTOR_INTEGRAL_CORNER,
            torque_max=v["steer_torque_max"], coulomb=v["steer_coulomb"],
            viscous=v["steer_viscous"], imu_x=v["imu_x"], imu_y=v["imu_y"], imu_z=v["imu_z"],
            pedal_x=v["pedal_x"], pedal_y=v["pedal_y"], pedal_z=v["pedal_z"],
            **tyre_config(tyre, mu))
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
        self.motor_torque = 0.0
        self.motor_torque_peak = 0.0
        self.motor_saturated_steps = 0
        self.steps = 0
        self._yaw_acc = 0.0
        self.phi_ddot = 0.0
        self._imu = np.zeros(6)
        self._u = np.zeros(9)
        self._evaluate()
        return self.state

    def _evaluate(self) -> None:
        out, u = self.model.advance(self._x, self.cfg, 0, self.dt, None, self._out, self._ubuf)
        self._absorb(out, u, 0)

    @property
    def _v(self) -> float:
        u = self._u
        if self.tyre == "rigid":
            return -self.model.rR * (u[4] + u[5])
        q3 = self._x[2]
        return float(u[0] * math.cos(q3) + u[1] * math.sin(q3))

    @property
    def state(self) -> np.ndarray:
        """``[x, y, psi, v, phi, phi_dot, delta, delta_dot]`` (paper conventions)."""
        s = self._x
        return np.array([s[0], -s[1], -s[2], self._v, -s[3], -s[_XU + 3], -s[6],
                         -s[_XU + 6]])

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
        return -float(self._u[5]), -float(self._u[7])

    @property
    def wheel_speed(self) -> float:
        """The rear wheel's rim speed, m/s (what its encoder measures; the ground speed when
        the tyre does not slip)."""
        return -self.model.rR * float(self._u[4] + self._u[5])

    @property
    def imu_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """The noise-free IMU at its mount: gyro (rad/s) and specific force (m/s^2) in the
        IMU's axes (x forward, y left, z up: the rear frame's benchmark axes with y and z
        flipped), from the multibody kinematics of the last state."""
        g = self._imu
        flip = np.array([1.0, -1.0, -1.0])
        return g[:3] * flip, g[3:] * flip

    @property
    def friction_use(self) -> dict:
        """Max ``|F| / (mu N)`` per wheel since the last reset."""
        return {"rear": self.contact.friction_use_rear, "front": self.contact.friction_use_front}

    def take_friction_window(self) -> dict:
        """Peak ``|F| / (mu N)`` per wheel since the previous call (or the last reset), and
        start a new window: what a status at a lower rate than the steps reports."""
        c = self.contact
        out = {"rear": c.window_rear, "front": c.window_front}
        c.window_rear = c.window_front = 0.0
        return out

    @property
    def tyre_report(self) -> dict:
        """Per wheel since the last reset: peak friction use, time saturated (s), longest
        slide (m)."""
        c = self.contact
        return {w: {"friction_use": getattr(c, f"friction_use_{w}"),
                    "saturated_s": getattr(c, f"saturated_s_{w}"),
                    "slide_max_m": getattr(c, f"slide_max_{w}")} for w in ("rear", "front")}

    @property
    def steer_report(self) -> dict:
        """The steer actuator since the last reset: peak torque (motor: the motor's; ideal:
        what the imposed motion took), Nm, and the fraction of steps at the torque limit."""
        return {"steer_torque_max_nm": float(self.motor_torque_peak),
                "steer_torque_saturated_frac": (self.motor_saturated_steps / self.steps
                                                if self.steps else 0.0)}

    # --------------------------------------------------------------- dynamics
    def _absorb(self, out, u, steps) -> None:
        o = dict(zip(OUT, out.tolist(), strict=True))   # Python floats: cheap to read
        self._u = u.copy()
        c = self.contact
        c.normal_rear, c.normal_front = o["n_rear"], o["n_front"]
        c.lateral_rear, c.lateral_front = o["lat_rear"], o["lat_front"]
        c.friction_use_rear = max(c.friction_use_rear, o["fu_rear"])
        c.friction_use_front = max(c.friction_use_front, o["fu_front"])
        c.window_rear = max(c.window_rear, o["fu_rear"])
        c.window_front = max(c.window_front, o["fu_front"])
        c.demand_peak_rear = max(c.demand_peak_rear, o["raw_rear"])
        c.demand_peak_front = max(c.demand_peak_front, o["raw_front"])
        c.saturated_s_rear += o["sat_rear_steps"] * self.dt
        c.saturated_s_front += o["sat_front_steps"] * self.dt
        c.slide_max_rear = max(c.slide_max_rear, o["slide_rear_max"])
        c.slide_max_front = max(c.slide_max_front, o["slide_front_max"])
        self.steer_torque = -o["steer_torque"]
        self.drive_torque = -o["drive_torque"]
        self.motor_torque = -o["motor_torque"]
        self.motor_torque_peak = max(self.motor_torque_peak, o["motor_peak"])
        self.motor_saturated_steps += int(o["motor_sat_steps"])
        self.steps += int(o["steps"])
        self.v_dot = o["v_dot"]
        self._yaw_acc = o["yaw_acc"]
        self.phi_ddot = -o["roll_acc"]
        self._imu = out[_OI["gyro_x"]:_OI["gyro_x"] + 6].copy()
        self.distance += o["distance"]
        if steps:
            self.last_input = -o["input"]
        status = int(o["status"])
        if status:
            self.fallen = True
            self.fall_reason = FALL_REASONS.get(status, "numerical")
            wheel = {2: "n_rear", 3: "n_front"}.get(status)
            if (self.tyre == "rigid" and wheel
                    and o[wheel] < UNLOADED_FRACTION * self._static_normal[wheel]):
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
            # PaperNoise.disturbance (bound) has its owner's steps(): one array per tick
            steps = getattr(getattr(self.disturbance, "__self__", self.disturbance), "steps",
                            None)
            if steps is not None:
                dist = -steps(self._time_at(0, h), h, n)
            else:
                dist = np.array([-self.disturbance(self._time_at(k, h)) for k in range(n)])
        out, u = self.model.advance(self._x, cfg, n, h, dist, self._out, self._ubuf)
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
