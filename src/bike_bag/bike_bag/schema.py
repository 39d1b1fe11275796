"""ROS 2 message definitions as MCAP ``ros2msg`` schemas (no rclpy import).

The schema of a channel is what rosbag2 writes: the type's own ``.msg`` text, then for every
type it depends on (recursively, each once) a separator line of 80 ``=``, a line
``MSG: pkg/Type`` and that type's ``.msg`` text. The texts are read from the installed interface
files ``<prefix>/share/<pkg>/msg/<Type>.msg`` of the ament prefixes (``AMENT_PREFIX_PATH``);
comments and constants are kept as they are (mcap_ros2's parser skips them).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

from bike_common.interfaces import (
    PRIMITIVES,
    ament_prefixes,
    field_dependencies,
    find_msg_file,
    full_type_name,
    split_type_name,
)
from bike_common.interfaces import InterfaceError as SchemaError

__all__ = ["PRIMITIVES", "SEPARATOR", "SchemaError", "ament_prefixes", "definition_text",
           "dependency_names", "field_dependencies", "find_msg_file", "full_type_name",
           "split_type_name"]

SEPARATOR = "=" * 80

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
