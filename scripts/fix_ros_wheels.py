"""Rewrite the build-machine paths that the ROS 2 PyPI wheels carry in their CMake exports.

The wheels are built under ``/opt/python/cp3XX-cp3XX`` and their exported CMake files point the
Python include directory and NumPy's include directory there. This rewrites both to the running
interpreter's own paths (``sysconfig`` and ``numpy.get_include()``), so
``rosidl_generate_interfaces`` can build the project's interfaces in this virtual environment.
Idempotent: a second run changes nothing. Prints how many files it changed.
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

PY_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
NP_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include"
)


def rewrite(root: Path) -> int:
    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    changed = 0
    for path in root.rglob("*.cmake"):
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        if "/opt/python/" not in text:
            continue
        new = NP_INCLUDE.sub(np_inc, text)
        new = PY_INCLUDE.sub(py_inc, new)
        if new != text:
            path.write_text(new, encoding="utf-8", errors="surrogateescape")
            changed += 1
    return changed


def main() -> int:
    root = Path(sys.prefix) / "share"
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        print(f"error: no Python.h in {sysconfig.get_paths()['include']}: install the Python "
              "development headers", file=sys.stderr)
        return 1
    print(f"fix_ros_wheels: rewrote {rewrite(root)} CMake files under {root}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
