"""A small ``ros2`` for the route where ROS 2 comes from the PyPI wheels, which have no ros2cli.

``scripts/env.sh`` puts ``scripts/ros2shim/ros2`` (which runs this module) on ``PATH`` only
where no real ``ros2`` exists, so the README's instructions read the same on both routes. It
does what the project's instructions use, the way ros2cli does it:

* ``ros2 run [--prefix PREFIX] PKG EXE [ARGS ...]``: ros2run's lookup (the package's prefix
  from the ament index, then ``<prefix>/lib/PKG/EXE``), ``--prefix`` put in front of the
  command (e.g. ``--prefix 'chrt -f 25'``), every argument after EXE (``--ros-args ...``)
  passed through; the executable replaces this process, so signals reach it directly;
* ``ros2 topic list [-t]``, ``ros2 topic echo TOPIC [--once] [-n N]`` (YAML, ``---`` between
  messages), ``ros2 topic hz TOPIC [--window N]``: without a daemon, discovery for
  ``--spin-time`` seconds; the subscription's reliability and durability follow the
  publishers' (ros2topic's choice);
* ``ros2 topic info TOPIC [-v]`` (the type, the publisher and subscription counts; with
  ``-v`` each endpoint's node and QoS);
* ``ros2 param list NODE``, ``ros2 param get NODE NAME`` and ``ros2 param set NODE NAME
  VALUE`` through rclpy's parameter services (VALUE is YAML: ``0.1``, ``true``,
  ``[1.0, 2.0]``, ``text``);
* ``ros2 service list [-t]`` and ``ros2 service call SERVICE TYPE [VALUES]`` (VALUES a YAML
  mapping of the request's fields, nested for sub-messages: ``"{names: [path_ahead_m]}"``;
  ros2service's output: the request, then the response), so the supervisor's e-stop and arm
  are a shell away (``ros2 service call /supervisor/estop std_srvs/srv/Trigger``);
* ``ros2 node list`` and ``ros2 node info NODE`` (subscribers, publishers, service servers
  and clients with their types);
* ``ros2 topic pub TOPIC TYPE [VALUES] [--once | --times N] [--rate HZ]`` (VALUES as for
  ``service call``; ros2topic's output);
* ``ros2 param dump NODE`` (a ROS parameter file on stdout);
* ``ros2 interface show TYPE`` (the installed ``.msg``/``.srv`` with nested types expanded:
  ``bike_common.interfaces.show_text``);
* ``ros2 lifecycle get NODE`` and ``ros2 lifecycle set NODE TRANSITION`` (the CAN bridge);
* ``ros2 bag info FILE`` and ``ros2 bag play FILE [...]``: the project's ``bike bag info`` and
  ``bike replay`` (MCAP, the options of those commands).

The calls that look at the graph (``topic list``, ``node list|info``, ``service list``,
``param``) ask the shim's daemon when one runs (``ros2 daemon start|stop|status``,
:mod:`bike_common.ros2_daemon`: warm calls answer at once) and start one for the next calls
when none does, as ros2cli does; ``--no-daemon`` (or ``BIKE_ROS2_DAEMON=0``) asks the graph
directly.

``ros2 action send_goal`` waits for the goal interface (issue 26 item 2). Any other verb
exits 2 with one line naming the supported ones and where the full CLI comes from. Exit
codes: 0 done, 1 not found or refused, 2 usage.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from pathlib import Path

SUPPORTED = ("run, topic list|echo|hz|info|pub, param get|set|list|dump, service list|call, "
             "node list|info, interface show, lifecycle get|set, bag info|play, "
             "daemon start|stop|status")
VERBS = ("run", "topic", "param", "service", "node", "interface", "lifecycle", "bag", "daemon")
FULL_CLI = ("the full ros2 CLI comes with ROS 2 Jazzy from apt (ros-jazzy-ros2cli, part of "
            "ros-jazzy-ros-base) or in the project's Docker image")


def _usage_error(text: str) -> int:
    print(f"ros2 (bike shim): {text}; supported: {SUPPORTED}; {FULL_CLI}", file=sys.stderr)
    return 2


# ---------------------------------------------------------------------------- run
def find_executable(package: str, executable: str) -> Path:
    """``<prefix>/lib/<package>/<executable>`` (ros2run's lookup); LookupError naming what is
    missing."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise LookupError(f"Package '{package}' not found") from None
    path = Path(prefix) / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        have = sorted(p.name for p in (Path(prefix) / "lib" / package).glob("*")
                      if p.is_file() and os.access(p, os.X_OK))
        raise LookupError(f"No executable '{executable}' in package '{package}' (has: "
                          f"{', '.join(have) or 'none'})")
    return path


def _run(args) -> int:
    try:
        path = find_executable(args.package, args.executable)
    except LookupError as exc:
        print(exc, file=sys.stderr)
        return 1
    cmd = [*shlex.split(args.prefix or ""), str(path), *args.argv]
    try:
        os.execvp(cmd[0], cmd)
    except OSError as exc:
        print(f"cannot run {cmd[0]}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    return 0  # pragma: no cover - execvp does not return


# ---------------------------------------------------------------------------- graph helpers
class _Node:
    """An rclpy node of this command (its own context)."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.node import Node

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = Node(f"{name}_{os.getpid()}", context=self.context,
                         start_parameter_services=False)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def spin_until(self, condition, timeout: float):
        end = time.monotonic() + timeout
        while True:
            value = condition()
            if value or time.monotonic() >= end:
                return value
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


# ---------------------------------------------------------------------------- daemon
#: ``0``: never use or start the daemon (tests that count processes set it)
DAEMON_ENV = "BIKE_ROS2_DAEMON"


def _daemon_enabled(args) -> bool:
    return (not getattr(args, "no_daemon", False)
            and os.environ.get(DAEMON_ENV, "").strip() != "0")


def _daemon(args, req: dict):
    """The daemon's answer (``ok`` true) to ``req``, or None: then the caller asks the graph
    itself. With no daemon running, one is started for the next calls (ros2cli's way)."""
    if not _daemon_enabled(args):
        return None
    from bike_common import ros2_daemon

    ans = ros2_daemon.request(req, timeout=float(req.get("timeout", 5.0)) + 2.0)
    if ans is None:
        _start_daemon()
        return None
    return ans if ans.get("ok") else None


def _start_daemon() -> int | None:
    """Start the daemon in its own session (it outlives this call); its pid."""
    import subprocess

    from bike_common import ros2_daemon

    log = ros2_daemon.socket_path().with_suffix(".log")
    try:
        with open(log, "ab") as out:
            p = subprocess.Popen([sys.executable, "-m", "bike_common.ros2_daemon"],
                                 stdin=subprocess.DEVNULL, stdout=out, stderr=out,
                                 start_new_session=True)
    except OSError:
        return None
    return p.pid


def _ns(data):
    """Plain data from the daemon as attribute objects, like the messages they came from."""
    from types import SimpleNamespace

    if isinstance(data, dict):
        return SimpleNamespace(**{k: _ns(v) for k, v in data.items()})
    if isinstance(data, list):
        return [_ns(v) for v in data]
    return data


def _daemon_cmd(args) -> int:
    """``ros2 daemon start|stop|status``."""
    from bike_common import ros2_daemon

    ans = ros2_daemon.request({"op": "ping"}, timeout=2.0)
    if args.daemon_cmd == "status":
        print("The daemon is running" if ans else "The daemon is not running")
        return 0 if ans else 1
    if args.daemon_cmd == "stop":
        if not ans:
            print("The daemon is not running")
            return 0
        ros2_daemon.request({"op": "stop"}, timeout=2.0)
        end = time.monotonic() + 5.0
        while ros2_daemon.socket_path().exists() and time.monotonic() < end:
            time.sleep(0.05)
        print("The daemon has been stopped")
        return 0
    if ans:
        print("The daemon is already running")
        return 0
    if _start_daemon() is None:
        print("The daemon could not be started", file=sys.stderr)
        return 1
    end = time.monotonic() + 20.0
    while time.monotonic() < end:
        if ros2_daemon.request({"op": "ping"}, timeout=1.0):
            print("The daemon has been started")
            return 0
        time.sleep(0.1)
    print("The daemon did not answer within 20 s", file=sys.stderr)
    return 1


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class (ImportError/AttributeError if absent)."""
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def to_plain(msg):
    """A message as plain Python data (dicts in field order, lists), for YAML output."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: to_plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("array", "ndarray"):
        return [to_plain(v) for v in msg]
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    if hasattr(msg, "item"):          # numpy scalars
        return msg.item()
    return msg


def _topic_qos(node, topic: str):
    """A subscription QoS every publisher of ``topic`` can serve (ros2topic's choice)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    infos = node.get_publishers_info_by_topic(topic)
    qos = QoSProfile(depth=10)
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                     for i in infos):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


def _topic_type(n: _Node, topic: str, timeout: float) -> str | None:
    def found():
        for name, types in n.node.get_topic_names_and_types():
            if name == topic and types:
                return types[0]
        return None

    return n.spin_until(found, timeout)


def _topic_list(args) -> int:
    ans = _daemon(args, {"op": "topics"})
    if ans is not None:
        topics = ans["topics"]
    else:
        n = _Node("ros2_topic_list")
        try:
            n.spin_for(args.spin_time)
            topics = sorted(n.node.get_topic_names_and_types())
        finally:
            n.close()
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _duration(d) -> str:
    ns = d.nanoseconds if hasattr(d, "nanoseconds") else int(d)
    return "Infinite" if ns <= 0 or ns >= 0x7FFFFFFFFFFFFFFF else f"{ns} nanoseconds"


#: rmw's node name of an endpoint whose node is not known yet
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def format_endpoint(info, kind: str) -> list[str]:
    """ros2topic's ``info -v`` block of one endpoint (rclpy TopicEndpointInfo)."""
    q = info.qos_profile
    return [f"Node name: {info.node_name}", f"Node namespace: {info.node_namespace}",
            f"Topic type: {info.topic_type}", f"Endpoint type: {kind}", "QoS profile:",
            f"  Reliability: {q.reliability.name}",
            f"  History (Depth): {q.history.name} ({q.depth})",
            f"  Durability: {q.durability.name}", f"  Lifespan: {_duration(q.lifespan)}",
            f"  Deadline: {_duration(q.deadline)}", f"  Liveliness: {q.liveliness.name}",
            f"  Liveliness lease duration: {_duration(q.liveliness_lease_duration)}", ""]


def _topic_info(args) -> int:
    n = _Node("ros2_topic_info")
    try:
        kind = _topic_type(n, args.topic, args.spin_time)
        if kind is None:
            print(f"Unknown topic '{args.topic}'", file=sys.stderr)
            return 1
        # an endpoint is discovered before its node's name (ros_discovery_info comes on its
        # own): wait for the names (at most the discovery time again)
        def endpoints():
            pubs = n.node.get_publishers_info_by_topic(args.topic)
            subs = n.node.get_subscriptions_info_by_topic(args.topic)
            named = all(i.node_name != UNKNOWN_NODE for i in (*pubs, *subs))
            return (pubs, subs) if named else None

        found = n.spin_until(endpoints, args.spin_time)
        pubs, subs = found or (n.node.get_publishers_info_by_topic(args.topic),
                               n.node.get_subscriptions_info_by_topic(args.topic))
    finally:
        n.close()
    print(f"Type: {kind}")
    if args.verbose:
        print()
    print(f"Publisher count: {len(pubs)}")
    if args.verbose:
        print()
        for info in pubs:
            print("\n".join(format_endpoint(info, "PUBLISHER")))
    print(f"Subscription count: {len(subs)}")
    if args.verbose:
        print()
        for info in subs:
            print("\n".join(format_endpoint(info, "SUBSCRIPTION")))
    return 0


def _subscribe(args, callback):
    n = _Node("ros2_topic")
    type_name = _topic_type(n, args.topic, args.spin_time)
    if type_name is None:
        n.close()
        print(f"topic {args.topic!r} not found (no publisher seen within {args.spin_time:g} s)",
              file=sys.stderr)
        return None
    try:
        cls = message_class(type_name)
    except (ImportError, AttributeError, ValueError):
        n.close()
        print(f"message type {type_name!r} of {args.topic} is not installed here",
              file=sys.stderr)
        return None
    n.node.create_subscription(cls, args.topic, callback, _topic_qos(n.node, args.topic))
    return n


def _topic_echo(args) -> int:
    import yaml

    limit = 1 if args.once else args.count
    seen = [0]

    def cb(msg):
        if limit and seen[0] >= limit:
            return
        sys.stdout.write(yaml.safe_dump(to_plain(msg), sort_keys=False,
                                        default_flow_style=False))
        sys.stdout.write("---\n")
        sys.stdout.flush()
        seen[0] += 1

    n = _subscribe(args, cb)
    if n is None:
        return 1
    try:
        while not (limit and seen[0] >= limit):
            n.executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        n.close()
    return 0


def hz_stats(stamps: list[float]) -> dict | None:
    """ros2 topic hz's figures from arrival times [s]: rate, min/max/std of the periods."""
    if len(stamps) < 2:
        return None
    d = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    mean = sum(d) / len(d)
    std = math.sqrt(sum((x - mean) ** 2 for x in d) / len(d))
    return {"rate": 1.0 / mean if mean > 0 else math.inf, "min": min(d), "max": max(d),
            "std": std, "window": len(stamps)}


def _topic_hz(args) -> int:
    stamps: list[float] = []

    def cb(_msg):
        stamps.append(time.monotonic())
        del stamps[:-args.window - 1]

    n = _subscribe(args, cb)
    if n is None:
        return 1
    try:
        next_print = time.monotonic() + 1.0
        while True:
            n.executor.spin_once(timeout_sec=0.05)
            if time.monotonic() >= next_print:
                next_print += 1.0
                s = hz_stats(stamps)
                if s is None:
                    print("no new messages", flush=True)
                    continue
                print(f"average rate: {s['rate']:.3f}\n\tmin: {s['min']:.3f}s max: "
                      f"{s['max']:.3f}s std dev: {s['std']:.5f}s window: {s['window']}",
                      flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        n.close()
    return 0


# ---------------------------------------------------------------------------- param
_VALUE_NAMES = {1: ("Boolean value is:", "bool_value"), 2: ("Integer value is:", "integer_value"),
                3: ("Double value is:", "double_value"), 4: ("String value is:", "string_value"),
                5: ("Byte values are:", "byte_array_value"),
                6: ("Boolean values are:", "bool_array_value"),
                7: ("Integer values are:", "integer_array_value"),
                8: ("Double values are:", "double_array_value"),
                9: ("String values are:", "string_array_value")}


def format_value(value) -> str:
    """ros2param's line for an rcl_interfaces/ParameterValue."""
    if value.type not in _VALUE_NAMES:
        return "Parameter not set."
    label, field = _VALUE_NAMES[value.type]
    v = getattr(value, field)
    if value.type >= 5:
        v = list(v)
    return f"{label} {v}"


def _node_name(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def _call(n: _Node, srv_type, service: str, request, timeout: float):
    client = n.node.create_client(srv_type, service)
    if not n.spin_until(client.service_is_ready, timeout):
        return None
    future = client.call_async(request)
    n.spin_until(future.done, timeout)
    return future.result() if future.done() else None


def _param_call(args, srv_type, service: str, request):
    """One call of NODE's parameter service ``service``; None (said on stderr) when the
    node does not answer within ``--timeout``."""
    node = _node_name(args.node)
    from bike_common.ros2_daemon import plain

    ans = _daemon(args, {"op": "param", "node": node, "service": service,
                         "request": plain(request), "timeout": args.timeout})
    if ans is not None:
        res = _ns(ans["response"])
    else:
        n = _Node("ros2_param")
        try:
            res = _call(n, srv_type, f"{node}/{service}", request, args.timeout)
        finally:
            n.close()
    if res is None:
        print(f"Node not found: {node} (no parameter service within {args.timeout:g} s)",
              file=sys.stderr)
    return res


def _param_get(args) -> int:
    from rcl_interfaces.srv import GetParameters

    res = _param_call(args, GetParameters, "get_parameters",
                      GetParameters.Request(names=[args.name]))
    if res is None:
        return 1
    line = format_value(res.values[0]) if res.values else "Parameter not set."
    print(line)
    return 0 if line != "Parameter not set." else 1


def _param_list(args) -> int:
    from rcl_interfaces.srv import ListParameters

    res = _param_call(args, ListParameters, "list_parameters", ListParameters.Request())
    if res is None:
        return 1
    print(f"{_node_name(args.node)}:")
    for name in sorted(res.result.names):
        print(f"  {name}")
    return 0


def _param_set(args) -> int:
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import get_parameter_value

    req = SetParameters.Request(parameters=[Parameter(
        name=args.name, value=get_parameter_value(args.value))])
    res = _param_call(args, SetParameters, "set_parameters", req)
    if res is None:
        return 1
    result = res.results[0]
    if result.successful:
        print("Set parameter successful")
        return 0
    print(f"Setting parameter failed: {result.reason}", file=sys.stderr)
    return 1


# ---------------------------------------------------------------------------- service, node
def fill_message(msg, values) -> None:
    """Set ``msg``'s fields from a mapping (nested mappings for sub-messages); ValueError
    naming the field that does not exist or does not take the value."""
    if values is None:
        return
    if not isinstance(values, dict):
        raise ValueError(f"want a mapping of field names, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f"{type(msg).__name__} has no field '{key}' (has: "
                             f"{', '.join(fields) or 'none'})")
        current = getattr(msg, key)
        if isinstance(value, dict) and hasattr(current, "get_fields_and_field_types"):
            fill_message(current, value)
            continue
        try:
            setattr(msg, key, _field_value(fields[key], value))
        except (AssertionError, TypeError, ValueError) as exc:
            raise ValueError(f"field '{key}' ({fields[key]}) does not take {value!r}: "
                             f"{' '.join(str(exc).split()) or type(exc).__name__}") from None


_INTS = {"octet", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
         "int64", "uint64"}


def _field_value(kind: str, value):
    """``value`` checked (and converted) for a field of type ``kind``: the generated setters
    of these message wheels do not check, so a wrong type would only fail at send."""
    import re

    m = re.fullmatch(r"sequence<(.+?)(?:, \d+)?>|(.+?)\[\d*\]", kind)
    if m:
        inner = m.group(1) or m.group(2)
        if not isinstance(value, list):
            raise TypeError("want a list")
        return [_field_value(inner, v) for v in value]
    if kind == "boolean":
        if not isinstance(value, bool):
            raise TypeError("want true or false")
        return value
    if kind in ("double", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError("want a number")
        return float(value)
    if kind in _INTS:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError("want an integer")
        return value
    if kind.startswith(("string", "wstring")):
        if not isinstance(value, str):
            raise TypeError("want a string")
        return value
    raise TypeError(f"the shim sets numbers, strings, booleans and lists of them ({kind}: "
                    "the full ros2 CLI)")


def _service_class(type_name: str):
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "srv":
        raise ValueError(f"service type '{type_name}': want pkg/srv/Type")
    try:
        return message_class(type_name)
    except (ImportError, AttributeError):
        raise ValueError(f"service type '{type_name}' not found") from None


def _repr(msg) -> str:
    """ros2service's one-line form: ``pkg.srv.Type_Request(field=value, ...)``."""
    mod = type(msg).__module__.split(".")
    name = ".".join(mod[:2] + [type(msg).__name__]) if len(mod) >= 2 else type(msg).__name__
    body = ", ".join(f"{f}={getattr(msg, f)!r}" for f in msg.get_fields_and_field_types())
    return f"{name}({body})"


def _service_call(args) -> int:
    import yaml

    try:
        srv = _service_class(args.type)
        values = yaml.safe_load(args.values) if args.values else None
        request = srv.Request()
        fill_message(request, values)
    except (ValueError, yaml.YAMLError) as exc:
        print(f"ros2 service call: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    n = _Node("ros2_service")
    try:
        client = n.node.create_client(srv, args.service)
        print("waiting for service to become available...", flush=True)
        if not n.spin_until(client.service_is_ready, args.timeout):
            print(f"no service {args.service} within {args.timeout:g} s", file=sys.stderr)
            return 1
        print(f"requester: making request: {_repr(request)}\n", flush=True)
        future = client.call_async(request)
        n.spin_until(future.done, args.timeout)
        if not future.done():
            print(f"{args.service} did not answer within {args.timeout:g} s", file=sys.stderr)
            return 1
        print(f"response:\n{_repr(future.result())}\n", flush=True)
        return 0
    finally:
        n.close()


def _names_and_types(args, what: str):
    ans = _daemon(args, {"op": f"{what}s"})
    if ans is not None:
        if what == "service":
            return [(name, types) for name, types in ans["services"]]
        return sorted(("/" + name if not ns or ns == "/" else f"{ns}/{name}", [])
                      for name, ns in ans["nodes"] if not name.startswith("ros2_"))
    n = _Node(f"ros2_{what}")
    try:
        n.spin_for(args.spin_time)
        if what == "service":
            return sorted(n.node.get_service_names_and_types())
        return sorted(("/" + name if not ns or ns == "/" else f"{ns}/{name}", [])
                      for name, ns in n.node.get_node_names_and_namespaces()
                      if not name.startswith("ros2_"))
    finally:
        n.close()


def _service_list(args) -> int:
    for name, types in _names_and_types(args, "service"):
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def _node_list(args) -> int:
    for name, _ in _names_and_types(args, "node"):
        print(name)
    return 0


def _node_info(args) -> int:
    """ros2node's ``node info``: the node's subscribers, publishers, service servers and
    clients with their types."""
    node = _node_name(args.node)
    ans = _daemon(args, {"op": "node_info", "node": node})
    if ans is not None and ans["info"] is not None:
        info = ans["info"]
        return _print_node_info(node, (
            ("Subscribers", info["subscribers"]), ("Publishers", info["publishers"]),
            ("Service Servers", info["service_servers"]),
            ("Service Clients", info["service_clients"])))
    ns, _, name = node.rpartition("/")
    ns = ns or "/"
    n = _Node("ros2_node_info")
    try:
        def known():
            return (name, ns) in n.node.get_node_names_and_namespaces()
        if not n.spin_until(known, args.spin_time):
            print(f"Unable to find node '{node}'", file=sys.stderr)
            return 1
        g = n.node
        sections = (
            ("Subscribers", g.get_subscriber_names_and_types_by_node(name, ns)),
            ("Publishers", g.get_publisher_names_and_types_by_node(name, ns)),
            ("Service Servers", g.get_service_names_and_types_by_node(name, ns)),
            ("Service Clients", g.get_client_names_and_types_by_node(name, ns)),
        )
    finally:
        n.close()
    return _print_node_info(node, sections)


def _print_node_info(node: str, sections) -> int:
    print(node)
    for title, entries in sections:
        print(f"  {title}:")
        for topic, types in sorted(entries):
            print(f"    {topic}: {', '.join(types)}")
    return 0


def _param_dump(args) -> int:
    """ros2param's ``param dump``: every parameter of NODE as a ROS parameter file (YAML,
    ``/node: ros__parameters: ...``, dotted names nested) on stdout."""
    import yaml
    from rcl_interfaces.srv import GetParameters, ListParameters

    res = _param_call(args, ListParameters, "list_parameters", ListParameters.Request())
    if res is None:
        return 1
    names = sorted(res.result.names)
    got = _param_call(args, GetParameters, "get_parameters", GetParameters.Request(names=names))
    if got is None:
        return 1
    params: dict = {}
    for name, value in zip(names, got.values, strict=False):
        where = params
        *path, leaf = name.split(".")
        for part in path:
            where = where.setdefault(part, {})
        where[leaf] = parameter_value(value)
    print(yaml.safe_dump({_node_name(args.node): {"ros__parameters": params}},
                         default_flow_style=False, sort_keys=True), end="")
    return 0


def parameter_value(value):
    """An ``rcl_interfaces/ParameterValue`` as plain Python (None when not set)."""
    field = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
             5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
             8: "double_array_value", 9: "string_array_value"}.get(value.type)
    if field is None:
        return None
    v = getattr(value, field)
    return [x.item() if hasattr(x, "item") else x for x in v] if value.type >= 5 else v


def _interface_show(args) -> int:
    from bike_common.interfaces import InterfaceError, show_text

    try:
        print(show_text(args.type), end="")
    except (InterfaceError, OSError) as exc:
        print(str(exc), file=sys.stderr)
        return 1
    return 0


_TRANSITION_RESULT = {True: "Transitioning successful", False: "Transitioning failed"}


def _lifecycle_get(args) -> int:
    """ros2lifecycle's ``lifecycle get NODE``: ``label [id]`` of its current state."""
    from lifecycle_msgs.srv import GetState

    n = _Node("ros2_lifecycle")
    try:
        res = _call(n, GetState, f"{_node_name(args.node)}/get_state", GetState.Request(),
                    args.timeout)
    finally:
        n.close()
    if res is None:
        print(f"Node not found: {_node_name(args.node)} (no lifecycle get_state service "
              f"within {args.timeout:g} s)", file=sys.stderr)
        return 1
    print(f"{res.current_state.label} [{res.current_state.id}]")
    return 0


def _lifecycle_set(args) -> int:
    """ros2lifecycle's ``lifecycle set NODE TRANSITION`` (a label such as ``configure`` or
    ``activate``, or its id), among the transitions the node offers now."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions

    node = _node_name(args.node)
    n = _Node("ros2_lifecycle")
    try:
        avail = _call(n, GetAvailableTransitions, f"{node}/get_available_transitions",
                      GetAvailableTransitions.Request(), args.timeout)
        if avail is None:
            print(f"Node not found: {node} (no lifecycle services within {args.timeout:g} s)",
                  file=sys.stderr)
            return 1
        offered = {t.transition.label: t.transition.id for t in avail.available_transitions}
        want = args.transition
        tid = offered.get(want)
        if tid is None and want.isdigit() and int(want) in offered.values():
            tid = int(want)
        if tid is None:
            print(f"Unknown transition requested '{want}', available ones are: "
                  f"{', '.join(sorted(offered)) or 'none'}", file=sys.stderr)
            return 1
        res = _call(n, ChangeState, f"{node}/change_state",
                    ChangeState.Request(transition=Transition(id=tid)), args.timeout)
    finally:
        n.close()
    if res is None:
        print(f"{node} did not answer the transition within {args.timeout:g} s",
              file=sys.stderr)
        return 1
    print(_TRANSITION_RESULT[bool(res.success)])
    return 0 if res.success else 1


def _topic_pub(args) -> int:
    """ros2topic's ``topic pub TOPIC TYPE [VALUES]``: VALUES a YAML mapping of the message's
    fields; once (``--once``), N times (``--times``) or until Ctrl-C, at ``--rate`` Hz. The
    publisher is reliable and volatile with a depth of 1, like ros2topic's default; it waits
    up to ``--wait-matching-subscriptions`` s for a subscriber first when the count is
    bounded, so a single message is not sent into an empty graph."""
    import yaml
    from rclpy.qos import QoSProfile

    try:
        parts = args.type.split("/")
        if len(parts) != 3 or parts[1] != "msg":
            raise ValueError(f"message type '{args.type}': want pkg/msg/Type")
        try:
            cls = message_class(args.type)
        except (ImportError, AttributeError):
            raise ValueError(f"message type '{args.type}' not found") from None
        msg = cls()
        fill_message(msg, yaml.safe_load(args.values) if args.values else None)
    except (ValueError, yaml.YAMLError) as exc:
        print(f"ros2 topic pub: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    times = 1 if args.once else args.times
    n = _Node("ros2_topic_pub")
    try:
        pub = n.node.create_publisher(cls, args.topic, QoSProfile(depth=1))
        wait = args.wait_matching_subscriptions
        if wait is None:
            wait = 1.0 if times else 0.0
        if wait > 0:
            n.spin_until(lambda: pub.get_subscription_count() > 0, wait)
        print("publisher: beginning loop", flush=True)
        period = 1.0 / args.rate
        sent = 0
        next_t = time.monotonic()
        while not times or sent < times:
            pub.publish(msg)
            sent += 1
            print(f"publishing #{sent}: {_repr(msg)}\n", flush=True)
            if times and sent >= times:
                break
            next_t += period
            n.spin_for(max(0.0, next_t - time.monotonic()))
        n.spin_for(0.1)   # the last sample leaves before the node goes (ros2topic waits too)
        return 0
    except KeyboardInterrupt:
        return 0
    finally:
        n.close()


def _bag(args) -> int:
    """``ros2 bag info FILE`` and ``ros2 bag play FILE [...]`` are the project's own bag
    commands (``bike bag info``, ``bike replay``): the executable replaces this process."""
    import shutil

    argv = (["bike", "bag", "info", *args.argv] if args.bag_cmd == "info"
            else ["bike", "replay", *args.argv])
    exe = shutil.which("bike")
    if exe is None:
        print("ros2 bag: the `bike` command is not on PATH (`. scripts/env.sh`)",
              file=sys.stderr)
        return 1
    sys.stdout.flush()
    os.execv(exe, argv)
    return 1   # not reached


# ---------------------------------------------------------------------------- main
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, like every usage error of the shim
        raise SystemExit(_usage_error(message))


def _spin_time(parser) -> None:
    parser.add_argument("--spin-time", type=float, default=2.0,
                        help="seconds to wait for discovery (default 2)")


def _no_daemon(parser) -> None:
    parser.add_argument("--no-daemon", action="store_true",
                        help="ask the graph directly, not the daemon (ros2 daemon)")


def _timeout(parser, what: str) -> None:
    parser.add_argument("--timeout", type=float, default=5.0,
                        help=f"seconds to wait for {what} (default 5)")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ros2", description=f"ros2 (bike shim): {SUPPORTED}. {FULL_CLI}.")
    sub = p.add_subparsers(dest="verb", parser_class=_Parser)
    r = sub.add_parser("run", help="run an executable of a package")
    r.add_argument("--prefix", default=None, help="command put in front of the executable")
    r.add_argument("package")
    r.add_argument("executable")
    r.add_argument("argv", nargs=argparse.REMAINDER)
    r.set_defaults(func=_run)
    t = sub.add_parser("topic", help="list, echo, hz, info, pub")
    tsub = t.add_subparsers(dest="topic_cmd", parser_class=_Parser)
    for name, func, help_ in (("list", _topic_list, "topics of the graph"),
                              ("echo", _topic_echo, "print the messages of a topic"),
                              ("hz", _topic_hz, "rate of a topic, once a second"),
                              ("info", _topic_info, "type, publishers and subscriptions")):
        s = tsub.add_parser(name, help=help_)
        if name != "list":
            s.add_argument("topic")
        else:
            s.add_argument("-t", "--show-types", action="store_true")
            _no_daemon(s)
        if name == "info":
            s.add_argument("-v", "--verbose", action="store_true",
                           help="each endpoint's node and QoS")
        _spin_time(s)
        if name == "echo":
            s.add_argument("--once", action="store_true")
            s.add_argument("-n", "--count", type=int, default=0, help="stop after N messages")
        if name == "hz":
            s.add_argument("-w", "--window", type=int, default=10000)
        s.set_defaults(func=func)
    s = tsub.add_parser("pub", help="publish a message")
    s.add_argument("topic")
    s.add_argument("type", help="pkg/msg/Type")
    s.add_argument("values", nargs="?", default=None, help="YAML mapping of message fields")
    s.add_argument("-r", "--rate", type=_positive, default=1.0, help="Hz (default 1)")
    s.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    s.add_argument("-t", "--times", type=int, default=0, help="publish N messages and exit")
    s.add_argument("-w", "--wait-matching-subscriptions", type=float, default=None,
                   metavar="S", help="wait up to S s for a subscriber first (default 1 "
                   "with --once or --times, else 0)")
    s.set_defaults(func=_topic_pub)
    pa = sub.add_parser("param", help="get, set, list, dump")
    psub = pa.add_subparsers(dest="param_cmd", parser_class=_Parser)
    for name, func in (("get", _param_get), ("set", _param_set), ("list", _param_list),
                       ("dump", _param_dump)):
        s = psub.add_parser(name)
        s.add_argument("node")
        if name not in ("list", "dump"):
            s.add_argument("name")
        if name == "set":
            s.add_argument("value")
        _timeout(s, "the node's parameter service")
        _no_daemon(s)
        s.set_defaults(func=func)
    sv = sub.add_parser("service", help="list, call")
    svsub = sv.add_subparsers(dest="service_cmd", parser_class=_Parser)
    s = svsub.add_parser("list")
    s.add_argument("-t", "--show-types", action="store_true")
    _spin_time(s)
    _no_daemon(s)
    s.set_defaults(func=_service_list)
    s = svsub.add_parser("call")
    s.add_argument("service")
    s.add_argument("type", help="pkg/srv/Type")
    s.add_argument("values", nargs="?", default=None, help="YAML mapping of request fields")
    _timeout(s, "the service and its answer")
    s.set_defaults(func=_service_call)
    nd = sub.add_parser("node", help="list, info")
    ndsub = nd.add_subparsers(dest="node_cmd", parser_class=_Parser)
    s = ndsub.add_parser("list")
    _spin_time(s)
    _no_daemon(s)
    s.set_defaults(func=_node_list)
    s = ndsub.add_parser("info")
    s.add_argument("node")
    _spin_time(s)
    _no_daemon(s)
    s.set_defaults(func=_node_info)
    it = sub.add_parser("interface", help="show")
    itsub = it.add_subparsers(dest="interface_cmd", parser_class=_Parser)
    s = itsub.add_parser("show")
    s.add_argument("type", help="pkg/msg/Type or pkg/srv/Type")
    s.set_defaults(func=_interface_show)
    lc = sub.add_parser("lifecycle", help="get, set")
    lcsub = lc.add_subparsers(dest="lifecycle_cmd", parser_class=_Parser)
    s = lcsub.add_parser("get")
    s.add_argument("node")
    _timeout(s, "the node's lifecycle service")
    s.set_defaults(func=_lifecycle_get)
    s = lcsub.add_parser("set")
    s.add_argument("node")
    s.add_argument("transition", help="configure, activate, deactivate, cleanup, shutdown...")
    _timeout(s, "the node's lifecycle services")
    s.set_defaults(func=_lifecycle_set)
    dm = sub.add_parser("daemon", help="start, stop, status (the graph cache of warm calls)")
    dmsub = dm.add_subparsers(dest="daemon_cmd", parser_class=_Parser)
    for name in ("start", "stop", "status"):
        dmsub.add_parser(name).set_defaults(func=_daemon_cmd)
    bg = sub.add_parser("bag", help="info, play (bike bag info, bike replay)")
    bgsub = bg.add_subparsers(dest="bag_cmd", parser_class=_Parser)
    for name in ("info", "play"):
        s = bgsub.add_parser(name, add_help=False)
        s.add_argument("argv", nargs=argparse.REMAINDER)
        s.set_defaults(func=_bag)
    return p


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"want a positive rate, got {text!r}")
    return v


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in VERBS + ("-h", "--help"):
        return _usage_error(f"'{argv[0]}' is not supported")
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # usage errors (one line, 2) and --help (0)
        return int(exc.code or 0)
    if getattr(args, "func", None) is None:
        return _usage_error("a verb and its command are needed")
    if args.verb == "run" and args.argv[:1] == ["--"]:
        args.argv = args.argv[1:]
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
