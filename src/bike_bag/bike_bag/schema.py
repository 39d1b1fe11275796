"""ROS 2 message definitions as MCAP ``ros2msg`` schemas (no rclpy import).

The schema of a channel is what rosbag2 writes: the type's own ``.msg`` text, then for every
type it depends on (recursively, each once) a separator line of 80 ``=``, a line
``MSG: pkg/Type`` and that type's ``.msg`` text. The texts are read from the installed interface
files ``<prefix>/share/<pkg>/msg/<Type>.msg`` of the ament prefixes (``AMENT_PREFIX_PATH``);
comments and constants are kept as they are (mcap_ros2's parser skips them).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

SEPARATOR = "=" * 80

#: Field types that are not messages (ROS 2 .msg primitive types and their aliases).
PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
    # ROS 1 aliases still accepted by the parsers
    "time", "duration",
})

_FIELD_TYPE = re.compile(r"^(?P<type>[A-Za-z][\w/]*)")


class SchemaError(LookupError):
    """A message definition could not be found or parsed."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    parts = [p for p in type_name.strip().split("/") if p]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f"not a message type name: {type_name!r} (want pkg/msg/Type)")


def full_type_name(type_name: str) -> str:
    """The ROS 2 form ``pkg/msg/Type`` (the MCAP schema name rosbag2 writes)."""
    pkg, name = split_type_name(type_name)
    return f"{pkg}/msg/{name}"


def ament_prefixes(env: dict[str, str] | None = None) -> list[Path]:
    """The ament prefixes, first wins (``AMENT_PREFIX_PATH``)."""
    value = (env if env is not None else os.environ).get("AMENT_PREFIX_PATH", "")
    return [Path(p) for p in value.split(os.pathsep) if p]


def find_msg_file(pkg: str, name: str, prefixes: Sequence[Path] | None = None) -> Path:
    """``share/<pkg>/msg/<name>.msg`` in the first prefix that has it."""
    prefixes = ament_prefixes() if prefixes is None else prefixes
    for prefix in prefixes:
        path = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    where = ", ".join(str(p) for p in prefixes) or "(AMENT_PREFIX_PATH is empty)"
    raise SchemaError(f"no definition of {pkg}/msg/{name}: share/{pkg}/msg/{name}.msg is not "
                      f"in any ament prefix ({where})")


def field_dependencies(text: str, pkg: str) -> list[tuple[str, str]]:
    """The message types the fields of one ``.msg`` text use, in order of appearance.

    Constants (``type NAME=value``) have primitive types and never add a dependency. A type
    without package is of the same package, except ``Header`` which is ``std_msgs/Header``.
    """
    deps: list[tuple[str, str]] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD_TYPE.match(line)
        if m is None:
            continue
        base = m.group("type")
        if base in PRIMITIVES:
            continue
        if "/" in base:
            dpkg, dname = split_type_name(base)
        elif base == "Header":
            dpkg, dname = "std_msgs", "Header"
        else:
            dpkg, dname = pkg, base
        if (dpkg, dname) not in deps:
            deps.append((dpkg, dname))
    return deps


def _read(pkg: str, name: str, prefixes: Sequence[Path] | None) -> str:
    try:
        return find_msg_file(pkg, name, prefixes).read_text(encoding="utf-8")
    except OSError as exc:
        raise SchemaError(f"cannot read the definition of {pkg}/msg/{name}: {exc}") from exc


def definition_text(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """The full ``ros2msg`` definition of ``type_name`` with all its dependencies.

    Dependencies are appended depth-first in order of first use, each exactly once, as
    ``SEPARATOR`` / ``MSG: pkg/Type`` / text (rosbag2's layout).

    Raises
    ------
    SchemaError
        When the type or one of its dependencies has no installed ``.msg`` file.
    """
    if prefixes is None:
        return _definition_cached(full_type_name(type_name), tuple(ament_prefixes()))
    return _definition(full_type_name(type_name), tuple(Path(p) for p in prefixes))


def _definition(type_name: str, prefixes: tuple[Path, ...]) -> str:
    pkg, name = split_type_name(type_name)
    root = _read(pkg, name, prefixes)
    parts = [root.rstrip("\n")]
    seen = {(pkg, name)}

    def visit(deps: Iterable[tuple[str, str]]) -> None:
        for dpkg, dname in deps:
            if (dpkg, dname) in seen:
                continue
            seen.add((dpkg, dname))
            text = _read(dpkg, dname, prefixes)
            parts.append(f"{SEPARATOR}\nMSG: {dpkg}/{dname}\n{text.rstrip(chr(10))}")
            visit(field_dependencies(text, dpkg))

    visit(field_dependencies(root, pkg))
    return "\n".join(parts) + "\n"


@lru_cache(maxsize=256)
def _definition_cached(type_name: str, prefixes: tuple[Path, ...]) -> str:
    return _definition(type_name, prefixes)


def dependency_names(definition: str) -> list[str]:
    """The ``pkg/Type`` names of the ``MSG:`` sections of a full definition text."""
    return [line[5:].strip() for line in definition.splitlines() if line.startswith("MSG: ")]
