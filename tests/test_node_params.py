"""Parameters at run time: every node applies a ``ros2 param set`` or refuses it, none accepts
and ignores it. Read from the code (ast): a module that declares node parameters
(``bike_common.node.declare_parameters``) either declares them all read-only
(``read_only=True`` on the call or on each ``ParamSpec``), registers a set-parameters callback
that applies or refuses (balance_node, mpc_node), or reads each writable parameter with
``get_parameter("NAME")`` where it uses it (viz_node). The refusal itself is seen live in
src/bike_common/test/test_ros2_shim.py (viz_node and plant_node through ``ros2 param set``)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _kw_true(call: ast.Call, name: str) -> bool:
    return any(k.arg == name and isinstance(k.value, ast.Constant) and k.value.value is True
               for k in call.keywords)


def _name(call: ast.Call) -> str:
    f = call.func
    return f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")


def node_modules() -> list[Path]:
    out = []
    for base in ("src", "hardware", "bringup"):
        for path in sorted((ROOT / base).glob("*/*/*.py")):
            if path.parent.name != "test" and "declare_parameters(" in path.read_text() \
                    and path.name != "node.py":
                out.append(path)
    return out


def verdict(path: Path) -> list[str]:
    """The writable parameters of a module that nothing applies (empty: fine)."""
    tree = ast.parse(path.read_text())
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    declares = [c for c in calls if _name(c) == "declare_parameters"]
    if not declares or all(_kw_true(c, "read_only") for c in declares):
        return []
    if any(_name(c) == "add_on_set_parameters_callback" for c in calls):
        return []
    read = {c.args[0].value for c in calls if _name(c) == "get_parameter" and c.args
            and isinstance(c.args[0], ast.Constant)}
    writable = [c.args[0].value for c in calls if _name(c) == "ParamSpec" and c.args
                and isinstance(c.args[0], ast.Constant) and not _kw_true(c, "read_only")]
    return sorted(set(writable) - read)


def test_the_rule_reader():
    assert node_modules(), "no node module found"
    names = {p.name for p in node_modules()}
    assert {"estimator_node.py", "plant_node.py", "viz_node.py", "balance_node.py"} <= names


def test_no_node_accepts_and_ignores_a_parameter():
    bad = {str(p.relative_to(ROOT)): v for p in node_modules() if (v := verdict(p))}
    assert not bad, f"writable parameters nothing applies (make them read-only): {bad}"
