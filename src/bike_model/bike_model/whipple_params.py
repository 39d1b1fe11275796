"""Parameter sets of the Whipple bicycle, in the benchmark's names and SI units (z down).

A parameter file is a YAML mapping with exactly these keys (Meijaard et al. 2007, Table 1)::

    w, c, lam, g, rR, mR, IRxx, IRyy, xB, zB, mB, IBxx, IByy, IBzz, IBxz,
    xH, zH, mH, IHxx, IHyy, IHzz, IHxz, rF, mF, IFxx, IFyy

``lam`` is the steer axis tilt from the vertical (rad), ``xB, zB, xH, zH`` are centre-of-mass
positions in the nominal configuration with the origin at the rear contact point (x forward,
z down, so a point above the ground has z < 0), inertias are about the body's centre of mass
in the nominal configuration's axes.

Built-in sets
-------------
``benchmark``
    Meijaard et al. 2007, Table 1 (also ``../shared/design/architecture.md``).
``paper``
    Persson et al.'s bicycle: Table I fixes the wheelbase ``w = b = 1.080``, trail
    ``c = 0.087``, head angle 72.95 deg (``lam = pi/2 - 72.95 deg``), ``g = 9.82``, the total mass
    23.72 kg and the centre of mass of the whole bicycle (``a = 0.473`` ahead of the rear
    contact, ``h = 0.515`` high). The rest is assumed, each item with its source:

    * wheels ``rR = rF = 0.34`` m: a 700C (ETRTO 622) rim with a 32 mm tyre;
    * wheel masses ``mR = mF = 2.0`` kg and inertias scaled from the benchmark's rear wheel
      (``IRyy = 0.12 (m/2) (r/0.3)^2``, ``IRxx = IRyy / 2``, a thin wheel);
    * front assembly (fork, handlebar, steer motor) ``mH = 3.0`` kg with its centre of mass on
      the steer axis 0.6 m above the ground, inertia the benchmark's front frame scaled by mass
      (3/4);
    * rear frame: the remaining mass, its centre of mass placed so that the whole bicycle's
      centre of mass is Table I's ``(a, h)``, inertia that of a uniform box 1.0 m long, 0.2 m
      wide and 0.6 m high (``IBxz = 0``).

Validation (:func:`validate`): every key present, no unknown key, finite numbers, positive
lengths ``w, rR, rF`` and ``g``, ``|lam| < pi/2``, positive masses, positive-definite inertia
tensors (wheels: ``IRxx, IRyy > 0``). A bad set raises :class:`WhippleParamsError` with a
one-line message naming the key.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .whipple_derive import PARAM_NAMES

__all__ = ["PARAM_NAMES", "WhippleParamsError", "BENCHMARK", "paper_set", "builtin",
           "validate", "load", "resolve", "as_array", "NAMED_SETS"]

NAMED_SETS = ("benchmark", "paper")


class WhippleParamsError(ValueError):
    """A Whipple parameter set is invalid; the message is one line naming the key."""


BENCHMARK = {
    "w": 1.02, "c": 0.08, "lam": math.pi / 10.0, "g": 9.81,
    "rR": 0.3, "mR": 2.0, "IRxx": 0.0603, "IRyy": 0.12,
    "xB": 0.3, "zB": -0.9, "mB": 85.0, "IBxx": 9.2, "IByy": 11.0, "IBzz": 2.8, "IBxz": 2.4,
    "xH": 0.9, "zH": -0.7, "mH": 4.0, "IHxx": 0.05892, "IHyy": 0.06, "IHzz": 0.00708,
    "IHxz": -0.00756,
    "rF": 0.35, "mF": 3.0, "IFxx": 0.1405, "IFyy": 0.28,
}


def paper_set() -> dict:
    """The ``paper`` set (see the module docstring for what is Table I and what is assumed)."""
    w, c, m, a, h, g = 1.080, 0.087, 23.72, 0.473, 0.515, 9.82
    lam = math.pi / 2.0 - math.radians(72.95)
    r = 0.34
    m_wheel = 2.0
    i_yy = 0.12 * (m_wheel / 2.0) * (r / 0.3) ** 2
    m_h = 3.0
    h_h = 0.6
    x_h = w + c - h_h * math.tan(lam)
    z_h = -h_h
    m_b = m - 2.0 * m_wheel - m_h
    x_b = (m * a - m_wheel * w - m_h * x_h) / m_b
    z_b = (-m * h + m_wheel * r + m_wheel * r - m_h * z_h) / m_b
    box_l, box_w, box_h = 1.0, 0.2, 0.6
    s = 0.75
    return {
        "w": w, "c": c, "lam": lam, "g": g,
        "rR": r, "mR": m_wheel, "IRxx": i_yy / 2.0, "IRyy": i_yy,
        "xB": x_b, "zB": z_b, "mB": m_b,
        "IBxx": m_b / 12.0 * (box_w**2 + box_h**2),
        "IByy": m_b / 12.0 * (box_l**2 + box_h**2),
        "IBzz": m_b / 12.0 * (box_l**2 + box_w**2),
        "IBxz": 0.0,
        "xH": x_h, "zH": z_h, "mH": m_h,
        "IHxx": BENCHMARK["IHxx"] * s, "IHyy": BENCHMARK["IHyy"] * s,
        "IHzz": BENCHMARK["IHzz"] * s, "IHxz": BENCHMARK["IHxz"] * s,
        "rF": r, "mF": m_wheel, "IFxx": i_yy / 2.0, "IFyy": i_yy,
    }


def builtin(name: str) -> dict:
    """A built-in set by name (``benchmark`` or ``paper``)."""
    if name == "benchmark":
        return dict(BENCHMARK)
    if name == "paper":
        return paper_set()
    raise WhippleParamsError(f"unknown parameter set '{name}' (named sets: "
                             f"{', '.join(NAMED_SETS)}, or a YAML file)")


def validate(values: dict, source: str = "parameters") -> dict:
    """Check a set; return it as ``{name: float}`` in :data:`PARAM_NAMES` order."""
    if not isinstance(values, dict):
        raise WhippleParamsError(f"{source}: expected a mapping of the benchmark parameters")
    unknown = [k for k in values if k not in PARAM_NAMES]
    if unknown:
        raise WhippleParamsError(f"{source}: unknown key '{unknown[0]}' (expected exactly: "
                                 f"{', '.join(PARAM_NAMES)})")
    out = {}
    for k in PARAM_NAMES:
        if k not in values:
            raise WhippleParamsError(f"{source}: missing key '{k}'")
        v = values[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise WhippleParamsError(f"{source}: '{k}' must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise WhippleParamsError(f"{source}: '{k}' must be finite, got {v}")
        out[k] = v
    for k in ("w", "rR", "rF", "g"):
        if out[k] <= 0.0:
            raise WhippleParamsError(f"{source}: '{k}' must be > 0, got {out[k]}")
    if abs(out["lam"]) >= math.pi / 2.0:
        raise WhippleParamsError(f"{source}: 'lam' must be within (-pi/2, pi/2), got "
                                 f"{out['lam']}")
    for k in ("mR", "mB", "mH", "mF"):
        if out[k] <= 0.0:
            raise WhippleParamsError(f"{source}: '{k}' (a mass) must be > 0, got {out[k]}")
    for k in ("IRxx", "IRyy", "IFxx", "IFyy"):
        if out[k] <= 0.0:
            raise WhippleParamsError(f"{source}: '{k}' (a wheel inertia) must be > 0, got "
                                     f"{out[k]}")
    for body in ("B", "H"):
        tensor = np.array([[out[f"I{body}xx"], 0.0, out[f"I{body}xz"]],
                           [0.0, out[f"I{body}yy"], 0.0],
                           [out[f"I{body}xz"], 0.0, out[f"I{body}zz"]]])
        ev = np.linalg.eigvalsh(tensor)
        if ev.min() <= 0.0:
            bad = f"I{body}xz" if out[f"I{body}xx"] > 0 and out[f"I{body}zz"] > 0 and \
                out[f"I{body}yy"] > 0 else next(
                    f"I{body}{a}" for a in ("xx", "yy", "zz") if out[f"I{body}{a}"] <= 0)
            raise WhippleParamsError(f"{source}: the inertia of body {body} is not positive "
                                     f"definite (check '{bad}', eigenvalues "
                                     f"{', '.join(f'{e:.4g}' for e in ev)})")
    return out


def load(path) -> dict:
    """Read and validate a YAML parameter file."""
    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise WhippleParamsError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "invalid YAML"
        raise WhippleParamsError(f"{path}: not valid YAML ({first})") from None
    return validate(data, str(path))


def resolve(spec) -> dict:
    """A set from a name (``benchmark``, ``paper``), a YAML path, or a mapping."""
    if isinstance(spec, dict):
        return validate(spec)
    s = str(spec)
    if s in NAMED_SETS:
        return validate(builtin(s), s)
    if s.endswith((".yaml", ".yml")) or Path(s).exists():
        return load(s)
    return builtin(s)  # raises with the list of names


def as_array(values: dict) -> np.ndarray:
    """The set as the float array the generated code takes (:data:`PARAM_NAMES` order)."""
    return np.array([float(values[k]) for k in PARAM_NAMES], dtype=float)
