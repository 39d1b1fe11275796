"""The package graph, derived from the code: every ``import`` of every ``.py`` under ``src/`` and
``hardware/`` (also the lazy ones inside functions), read with :mod:`ast`.

Three rules:

* layering: a package imports only from packages of a lower layer (:data:`LAYER`); hardware
  packages only from the foundation (:data:`FOUNDATION`);
* no import cycle between modules;
* every package or third-party module a file imports is declared in its package's
  ``package.xml`` (``depend``/``exec_depend``; ``test_depend`` also counts for files under
  ``test/``), under the rosdep key of :data:`ROSDEP_KEYS`, and that key resolves for Ubuntu
  noble in the rosdep snapshot ``<repo>/../shared/rosdep`` or the project's ``rosdep/bike.yaml``.
  Without the snapshot beside the checkout (a clone of its own) the keys are checked against
  ``rosdep/snapshot_keys.yaml``, which the project carries (derived from the snapshot by
  ``scripts/rosdep_snapshot.py``; where the snapshot is present, a test checks it is current).
"""

from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
ROSDEP_SNAPSHOT = ROOT.parent / "shared" / "rosdep"
PROJECT_ROSDEP = ROOT / "rosdep" / "bike.yaml"
CARRIED_KEYS = ROOT / "rosdep" / "snapshot_keys.yaml"

#: Layers, lowest first: a package may import a package of a lower number only.
LAYER = {
    "bike_msgs": 0,
    "bike_common": 1,
    "bike_model": 2,
    "bike_balance": 3,
    "bike_bag": 3,
    "bike_viz": 3,
    "bike_mpc": 4,
    "bike_estimation": 4,
    "bike_supervisor": 4,
    "bike_sim": 5,
    "bike_can_bridge": 6,
    "bike_bringup": 7,
}
#: What hardware packages may import besides themselves.
FOUNDATION = {"bike_msgs", "bike_common", "bike_model"}
HARDWARE = {"bike_can_bridge"}

#: Third-party Python modules -> rosdep key (ROS packages map to their own name and are not
#: listed). A module missing here fails the test: add it with its key.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
    "can": "python3-can",
    "cantools": "python3-cantools-pip",
    "can_remote": "python3-can-remote-pip",
    "filterpy": "python3-filterpy-pip",
    "pymap3d": "python3-pymap3d",
    "cvxpy": "python3-cvxpy-pip",
    "osqp": "python3-osqp-pip",
    "mcap": "python3-mcap-pip",
    "mcap_ros2": "mcap-ros2-support",
    "sympy": "python3-sympy",
    "dtk": "python3-dynamicisttoolkit-pip",
    "symbrim": "python3-symbrim-pip",
    "dask": "python3-dask-pip",
    "distributed": "python3-distributed-pip",
    "pyarrow": "python3-pyarrow-pip",
    "threadpoolctl": "python3-threadpoolctl-pip",
    "tqdm": "python3-tqdm",
    "psutil": "python3-psutil",
    "foxglove": "python3-foxglove-sdk-pip",
    "websocket": "python3-websocket",
}
#: Modules of ROS packages (rosdep key = module name, found in jazzy_packages.txt).
ROS_MODULES = {"rclpy", "ament_index_python", "builtin_interfaces", "diagnostic_msgs",
               "geometry_msgs", "lifecycle_msgs", "nav_msgs", "rcl_interfaces",
               "rosgraph_msgs", "sensor_msgs", "std_msgs", "std_srvs", "tf2_msgs",
               "visualization_msgs"}


class Source:
    """One ``.py`` file: its package, module name (None for tests/scripts) and imports."""

    def __init__(self, path: Path, package: str, module: str | None, is_test: bool):
        self.path, self.package, self.module, self.is_test = path, package, module, is_test
        self.imports: list[tuple[str, int]] = []   # (absolute dotted name, line)


def _packages() -> dict[str, Path]:
    found = {}
    for base in (ROOT / "src", ROOT / "hardware", ROOT / "bringup"):
        for xml in sorted(base.glob("*/package.xml")):
            found[ET.parse(xml).getroot().findtext("name")] = xml.parent
    return found


def _module_name(pkg_dir: Path, path: Path) -> str:
    parts = list(path.relative_to(pkg_dir).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources(packages: dict[str, Path]) -> list[Source]:
    out = []
    for name, pkg_dir in packages.items():
        for path in sorted(pkg_dir.rglob("*.py")):
            rel = path.relative_to(pkg_dir)
            if rel.parts == ("setup.py",):
                continue
            is_test = rel.parts[0] == "test"
            src = Source(path, name, None if is_test else _module_name(pkg_dir, path), is_test)
            tree = ast.parse(path.read_text(), str(path))
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    src.imports += [(a.name, node.lineno) for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    base = _absolute(src, node)
                    # ``from pkg import mod`` imports pkg.mod when that is a module
                    src.imports += [(f"{base}.{a.name}", node.lineno) for a in node.names]
            out.append(src)
    return out


def _absolute(src: Source, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module
    assert src.module is not None, f"{src.path}: relative import outside a package"
    is_pkg = src.path.name == "__init__.py"
    parts = src.module.split(".")
    keep = len(parts) - node.level + (1 if is_pkg else 0)
    base = parts[:keep]
    return ".".join(base + ([node.module] if node.module else []))


def _resolve(name: str, modules: set[str]) -> str | None:
    """The longest prefix of ``name`` that is a project module."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        cand = ".".join(parts[:n])
        if cand in modules:
            return cand
    return None


@pytest.fixture(scope="module")
def graph():
    packages = _packages()
    return packages, _sources(packages)


def test_every_package_has_a_layer(graph):
    packages, _ = graph
    assert set(packages) == set(LAYER), "place each package in LAYER"


def test_no_upward_import(graph):
    _, sources = graph
    bad = []
    for src in sources:
        for name, line in src.imports:
            top = name.split(".")[0]
            if top not in LAYER or top == src.package:
                continue
            ok = LAYER[top] < LAYER[src.package] and (
                src.package not in HARDWARE or top in FOUNDATION)
            if not ok:
                bad.append(f"{src.path.relative_to(ROOT)}:{line} {src.package} imports {name}")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


#: Modules that are ROS infrastructure and may import rclpy although not named ``*_node.py``:
#: the node helpers, the executor, the ros2 shim, the DDS probe, the orchestrator's monitor
#: node and the path publisher (a node whose executable is ``path_publisher``).
ROS_INFRASTRUCTURE = {"bike_common.node", "bike_common.executor", "bike_common.ros2_shim",
                      "bike_common.ros2_daemon",
                      "bike_common.dds_probe", "bike_bringup.graph", "bike_sim.path_publisher"}


def test_only_node_modules_import_rclpy(graph):
    """Algorithms live in modules without rclpy: a core module (not ``*_node.py``, not listed
    ROS infrastructure) that imports rclpy fails here."""
    _, sources = graph
    bad = [f"{src.path.relative_to(ROOT)}:{line}" for src in sources
           if src.module and not src.is_test and not src.path.name.endswith("_node.py")
           and src.module not in ROS_INFRASTRUCTURE
           for name, line in src.imports if name.split(".")[0] == "rclpy"]
    assert not bad, "core modules importing rclpy (wiring belongs in *_node.py):\n" + \
        "\n".join(bad)


def test_the_directories_follow_the_layers(graph):
    """``src/`` holds the layers below the hardware, ``hardware/`` the hardware, ``bringup/``
    the graph on top: no package imports a package of a directory further up."""
    packages, sources = graph
    rank = {"src": 0, "hardware": 1, "bringup": 2}
    where = {name: rank[d.relative_to(ROOT).parts[0]] for name, d in packages.items()}
    bad = [f"{src.path.relative_to(ROOT)}:{line} imports {name}"
           for src in sources for name, line in src.imports
           if name.split(".")[0] in where and where[name.split(".")[0]] > where[src.package]]
    assert not bad, "imports from a directory further up:\n" + "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_module_cycle(graph):
    _, sources = graph
    modules = {s.module for s in sources if s.module}
    edges: dict[str, set[str]] = {}
    for src in sources:
        if not src.module:
            continue
        for name, _ in src.imports:
            target = _resolve(name, modules)
            if target and target != src.module:
                edges.setdefault(src.module, set()).add(target)
    cycles = _cycles(edges)
    assert not cycles, "module import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_cycle_finder_finds_a_lazy_cycle():
    """The finder itself: a two-module cycle and a three-module one, a self-loop-free tree."""
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b", "c"}, "b": {"c"}}) == []


def _declared(pkg_dir: Path) -> tuple[set[str], set[str]]:
    root = ET.parse(pkg_dir / "package.xml").getroot()
    run = {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}
    test = run | {e.text.strip() for e in root.iter("test_depend")}
    return run, test


def _key(top: str) -> str | None:
    if top in LAYER or top in ROS_MODULES:
        return top
    return ROSDEP_KEYS.get(top)


def test_every_import_is_declared(graph):
    packages, sources = graph
    declared = {name: _declared(d) for name, d in packages.items()}
    missing, unknown = set(), set()
    for src in sources:
        run, test = declared[src.package]
        have = test if src.is_test else run
        for name, line in src.imports:
            top = name.split(".")[0]
            if top in sys.stdlib_module_names or top == src.package or top == "__future__":
                continue
            if src.is_test and (ROOT / "tests" / f"{top}.py").is_file():
                continue   # the project's own test helpers (tests/ is on the test path)
            key = _key(top)
            if key is None:
                unknown.add(f"{src.path.relative_to(ROOT)}:{line} {top}")
            elif key not in have:
                tag = "test_depend" if src.is_test else "exec_depend"
                missing.add(f"{src.package}/package.xml: <{tag}>{key}</{tag}> "
                            f"({src.path.relative_to(ROOT)}:{line})")
    assert not unknown, "modules without a rosdep key in ROSDEP_KEYS:\n" + "\n".join(
        sorted(unknown))
    assert not missing, "undeclared imports:\n" + "\n".join(sorted(missing))


def _noble_rule(entry) -> bool:
    """Whether a rosdep entry installs something on Ubuntu noble (scripts/rosdep_snapshot.py,
    which derives the carried keys with the same rule)."""
    from rosdep_snapshot import noble_rule  # scripts/ is on the test path (pyproject.toml)

    return noble_rule(entry)


def _carried() -> dict:
    return yaml.safe_load(CARRIED_KEYS.read_text()) or {}


def _jazzy_packages() -> set[str]:
    if ROSDEP_SNAPSHOT.is_dir():
        return set((ROSDEP_SNAPSHOT / "jazzy_packages.txt").read_text().split())
    return {k for k, where in _carried().items() if where == "jazzy"}


def _resolvable_keys() -> set[str]:
    """The snapshot's noble keys (the carried subset without it) and the project's own."""
    if ROSDEP_SNAPSHOT.is_dir():
        keys = set((ROSDEP_SNAPSHOT / "jazzy_packages.txt").read_text().split())
        sources = sorted(ROSDEP_SNAPSHOT.glob("*.yaml"))
    else:
        keys, sources = set(_carried()), []
    for path in [*sources, PROJECT_ROSDEP]:
        db = yaml.safe_load(path.read_text()) or {}
        keys |= {k for k, v in db.items() if _noble_rule(v)}
    return keys


def test_the_carried_keys_are_the_snapshots():
    """rosdep/snapshot_keys.yaml says what the snapshot says (an extra check: it needs the
    snapshot beside the checkout)."""
    if not ROSDEP_SNAPSHOT.is_dir():
        pytest.skip(f"no rosdep snapshot at {ROSDEP_SNAPSHOT} (a clone of its own)")
    jazzy = set((ROSDEP_SNAPSHOT / "jazzy_packages.txt").read_text().split())
    dbs = {p.name: yaml.safe_load(p.read_text()) or {} for p in ROSDEP_SNAPSHOT.glob("*.yaml")}
    for key, where in _carried().items():
        assert key in jazzy if where == "jazzy" else _noble_rule(dbs[where].get(key)), key
    # and it is current: every key the project declares that the snapshot resolves is in it
    import subprocess

    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "rosdep_snapshot.py"),
                          "--check"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


#: Stand-ins for standard interface packages the PyPI wheels lack (ros2_ws/wheel_compat).
WHEEL_COMPAT = ROOT / "ros2_ws" / "wheel_compat"


def _compat_packages() -> dict[str, Path]:
    return {ET.parse(x).getroot().findtext("name"): x.parent
            for x in sorted(WHEEL_COMPAT.glob("*/package.xml"))}


def test_wheel_compat_packages_stand_in_for_jazzy_ones(graph):
    """Each is a released Jazzy package of the same name (built only where /opt/ros/jazzy lacks
    it: the Makefile), never a project package, and only defines messages."""
    packages, _ = graph
    compat = _compat_packages()
    assert "tf2_msgs" in compat
    jazzy = _jazzy_packages()
    assert set(compat) <= jazzy and not set(compat) & set(packages)
    for name, d in compat.items():
        assert {p.name for p in d.iterdir()} <= {"package.xml", "CMakeLists.txt", "msg"}, name
    assert "wheel_compat" in (ROOT / "Makefile").read_text()


def test_every_declared_key_resolves(graph):
    packages, _ = graph
    keys = _resolvable_keys() | set(packages)
    bad = []
    for name, pkg_dir in {**packages, **_compat_packages()}.items():
        root = ET.parse(pkg_dir / "package.xml").getroot()
        for tag in ("depend", "exec_depend", "test_depend", "build_depend",
                    "buildtool_depend"):
            bad += [f"{name}: <{tag}>{e.text}" for e in root.iter(tag)
                    if e.text.strip() not in keys]
    assert not bad, "rosdep keys that do not resolve for noble:\n" + "\n".join(bad)
    assert set(ROSDEP_KEYS.values()) <= keys


def test_rosdep_rule_reading():
    """The noble rule reader on the forms the snapshot uses."""
    assert _noble_rule({"ubuntu": ["python3-x"]})
    assert _noble_rule({"ubuntu": {"pip": {"packages": ["x"]}}})
    assert _noble_rule({"*": {"pip": {"packages": ["x"]}}})
    assert _noble_rule({"ubuntu": {"*": ["python3-x"], "focal": None}})
    assert not _noble_rule({"ubuntu": {"*": ["python3-x"], "noble": None}})
    assert not _noble_rule({"debian": ["python3-x"]})
    assert not _noble_rule({"ubuntu": None})


def test_every_package_is_under_the_license_the_repository_carries():
    # LICENSE: the Apache License 2.0 text as the ASF publishes it (every package says so)
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    xmls = [*ROOT.glob("src/*/package.xml"), *ROOT.glob("hardware/*/package.xml"),
            *ROOT.glob("bringup/*/package.xml")]
    assert len(xmls) >= 10
    for xml in xmls:
        lic = [e.text for e in ET.parse(xml).getroot().findall("license")]
        assert lic == ["Apache-2.0"], (xml, lic)
