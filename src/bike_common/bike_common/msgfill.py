"""Fill any ROS message with seeded random values and compare messages field by field.

Works on the generated Python classes through their ``get_fields_and_field_types()``; used by
the DDS round-trip test and by fuzz-style tests of the nodes. No rclpy import.
"""

from __future__ import annotations

import importlib
import random
import re
import string

import numpy as np

_ARRAY = re.compile(r"^(?P<base>[^\[<]+)(?:<=(?P<bound>\d+))?(?:\[(?P<size>\d*)\])?$")
_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "byte": (0, 255), "char": (0, 255),
    "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1),
}


def message_class(type_name: str):
    """``'pkg/Msg'`` or ``'pkg/msg/Msg'`` -> the generated class."""
    parts = type_name.split("/")
    pkg, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _scalar(base: str, rng: random.Random):
    if base in ("double", "float64"):
        return rng.uniform(-1e6, 1e6)
    if base in ("float", "float32"):
        return float(np.float32(rng.uniform(-1e3, 1e3)))
    if base in ("boolean", "bool"):
        return rng.random() < 0.5
    if base in ("octet",):
        return bytes([rng.randrange(256)])
    if base in _INT_RANGES:
        lo, hi = _INT_RANGES[base]
        return rng.randint(lo, hi)
    if base.startswith("string") or base.startswith("wstring"):
        return "".join(rng.choice(string.ascii_letters + " _-") for _ in range(rng.randint(0, 12)))
    raise TypeError(f"unsupported field type {base}")


def _value(ftype: str, rng: random.Random):
    m = _ARRAY.match(ftype)
    if m is None:
        raise TypeError(f"cannot parse field type {ftype}")
    base, size = m.group("base"), m.group("size")
    is_seq = ftype.startswith("sequence<")
    if is_seq:
        inner = ftype[len("sequence<"):-1].split(",")[0]
        return [_value(inner, rng) for _ in range(rng.randint(0, 4))]
    if size is not None:
        n = int(size) if size else rng.randint(0, 4)
        return [_value(base, rng) for _ in range(n)]
    if "/" in base:
        return fill(message_class(base)(), rng)
    return _scalar(base, rng)


def fill(msg, rng: random.Random):
    """Set every field of ``msg`` to a random value (recursively); returns ``msg``."""
    for name, ftype in msg.get_fields_and_field_types().items():
        if name == "nanosec":
            setattr(msg, name, rng.randint(0, 999_999_999))
            continue
        setattr(msg, name, _value(ftype, rng))
    return msg


def to_plain(msg):
    """A message as nested dicts/lists of Python scalars (for exact comparison and JSON)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: to_plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if isinstance(msg, np.ndarray):
        return [x.item() for x in msg]
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == "array":
        return [to_plain(x) for x in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def diff(a, b, path: str = "") -> list[str]:
    """Field paths where the plain forms ``a`` and ``b`` differ (exact comparison)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += diff(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += diff(x, y, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]
