"""Installed ROS 2 interface files: where the ``.msg`` (or ``.srv``) file of a type is, and
the message types a definition uses (no rclpy import).

The files are the ones rosidl installs, ``<prefix>/share/<pkg>/<msg|srv>/<Type>.<ext>``, in
the ament prefixes (``AMENT_PREFIX_PATH``, first wins). ``bike_bag.schema`` builds MCAP
schemas from them; the ``ros2`` shim's ``interface show`` prints them.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

#: Field types that are not messages (ROS 2 .msg primitive types and their aliases).
PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
    # ROS 1 aliases still accepted by the parsers
    "time", "duration",
})

_FIELD_TYPE = re.compile(r"^(?P<type>[A-Za-z][\w/]*)")


class InterfaceError(LookupError):
    """An interface definition could not be found or parsed."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``."""
    parts = [p for p in type_name.strip().split("/") if p]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise InterfaceError(f"not a message type name: {type_name!r} (want pkg/msg/Type)")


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
    raise InterfaceError(f"no definition of {pkg}/msg/{name}: share/{pkg}/msg/{name}.msg is not "
                      f"in any ament prefix ({where})")


def field_message_type(line: str, pkg: str) -> tuple[str, str] | None:
    """``(pkg, Type)`` of the message type of one field line of a definition of package
    ``pkg``; None for a primitive, a constant's line, a comment or blank line.

    A type without package is of the same package, except ``Header`` which is
    ``std_msgs/Header``. Constants (``type NAME=value``) have primitive types.
    """
    bare = line.split("#", 1)[0].strip()
    m = _FIELD_TYPE.match(bare)
    if m is None or m.group("type") in PRIMITIVES:
        return None
    base = m.group("type")
    if "/" in base:
        return split_type_name(base)
    if base == "Header":
        return "std_msgs", "Header"
    return pkg, base


def field_dependencies(text: str, pkg: str) -> list[tuple[str, str]]:
    """The message types the fields of one ``.msg`` text use, in order of appearance."""
    deps: list[tuple[str, str]] = []
    for raw in text.splitlines():
        dep = field_message_type(raw, pkg)
        if dep is not None and dep not in deps:
            deps.append(dep)
    return deps


def find_interface_file(type_name: str, prefixes: Sequence[Path] | None = None) -> Path:
    """The installed file of ``pkg/msg/Type`` or ``pkg/srv/Type``."""
    parts = [p for p in type_name.strip().split("/") if p]
    if len(parts) != 3 or parts[1] not in ("msg", "srv"):
        raise InterfaceError(f"not an interface type name: {type_name!r} (want pkg/msg/Type "
                             "or pkg/srv/Type)")
    pkg, kind, name = parts
    prefixes = ament_prefixes() if prefixes is None else prefixes
    for prefix in prefixes:
        path = Path(prefix) / "share" / pkg / kind / f"{name}.{kind}"
        if path.is_file():
            return path
    raise InterfaceError(f"Unknown interface '{type_name}' (share/{pkg}/{kind}/{name}.{kind} "
                         "is in no ament prefix)")


def show_text(type_name: str, prefixes: Sequence[Path] | None = None) -> str:
    """What ``ros2 interface show TYPE`` prints: the interface file as installed, and under
    each field of a message type that type's fields, one tab deeper per level, without
    their comments and blank lines (ros2interface's default)."""
    path = find_interface_file(type_name, prefixes)
    pkg = type_name.strip("/").split("/")[0]
    out: list[str] = []

    def expand(text: str, owner: str, depth: int, comments: bool) -> None:
        for raw in text.splitlines():
            line = raw.rstrip()
            bare = line.split("#", 1)[0].strip()
            if not comments and not bare and line.strip() != "---":
                continue
            out.append("\t" * depth + (line if comments else bare))
            dep = None if bare == "---" else field_message_type(bare, owner)
            if dep is None:
                continue
            dpkg, dname = dep
            dtext = find_msg_file(dpkg, dname, prefixes).read_text(encoding="utf-8")
            expand(dtext, dpkg, depth + 1, comments=False)

    expand(path.read_text(encoding="utf-8"), pkg, 0, comments=True)
    return "\n".join(out).rstrip("\n") + "\n"
