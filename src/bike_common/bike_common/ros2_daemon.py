"""The ``ros2`` shim's daemon: one long-lived node that knows the graph, so a warm call answers
at once (ros2cli's daemon does the same for ``ros2 topic list`` and friends).

A shim call on its own starts rclpy, joins the domain and waits for discovery: about 2.7 s
each. The daemon stays in the domain; the shim asks it over a Unix socket (no network: the
socket is a file in a directory only this user can open) for the topics, nodes, services, a
node's endpoints and the parameter services' answers, and prints them as before.

* One daemon per user and per DDS setup: the socket's name holds the domain id and a digest
  of ``RMW_IMPLEMENTATION``, ``FASTRTPS_DEFAULT_PROFILES_FILE`` and ``AMENT_PREFIX_PATH``
  (:func:`socket_path`), so a shell in another domain gets its own.
* Requests are one JSON line, answers one JSON line: ``{"op": "topics"}``, ``"nodes"``,
  ``"services"``, ``{"op": "node_info", "node": "/plant_node"}``, ``{"op": "param",
  "node": ..., "service": "get_parameters", "request": {...}}`` (the request's fields as
  YAML-like plain data) and ``{"op": "ping"}``.
* It ends after ``--idle-exit`` seconds without a request (default 30 min), on SIGINT or
  SIGTERM, or on ``ros2 daemon stop``.

Run as ``python -m bike_common.ros2_daemon`` (the shim starts it: ``ros2 daemon start``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import socket
import socketserver
import sys
import threading
import time
from pathlib import Path

#: environment that decides which graph a daemon sees
KEY_VARS = ("ROS_DOMAIN_ID", "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE",
            "AMENT_PREFIX_PATH")
IDLE_EXIT_S = 1800.0
#: longest socket path used (Linux's limit is 107 bytes)
MAX_SOCKET_PATH = 100


def socket_path(env: dict[str, str] | None = None) -> Path:
    """The daemon's socket for this user and DDS setup (the directory is created 0700)."""
    env = os.environ if env is None else env
    digest = hashlib.sha256("\0".join(env.get(k, "") for k in KEY_VARS).encode()).hexdigest()
    name = f"domain{env.get('ROS_DOMAIN_ID', '0') or '0'}-{digest[:12]}.sock"
    base = Path(env.get("XDG_RUNTIME_DIR") or "/tmp") / f"bike-ros2-daemon-{os.getuid()}"
    if len(str(base / name)) > MAX_SOCKET_PATH:   # a Unix socket's path is short
        base = Path("/tmp") / f"bike-ros2-daemon-{os.getuid()}"
    base.mkdir(mode=0o700, exist_ok=True)
    return base / name


def request(req: dict, env: dict[str, str] | None = None, timeout: float = 5.0):
    """The daemon's answer to ``req`` (a dict), or None when no daemon answers."""
    path = socket_path(env)
    if not path.exists():
        return None
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout)
            s.connect(str(path))
            s.sendall((json.dumps(req) + "\n").encode())
            buf = b""
            while not buf.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    break
                buf += chunk
    except OSError:
        return None
    try:
        return json.loads(buf)
    except ValueError:
        return None


# ------------------------------------------------------------------------------------ server
class _Graph:
    """The daemon's node, spun in its own thread; the methods answer requests."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = Node(f"_ros2_daemon_{os.getpid()}", context=self.context,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients: dict[tuple[str, str], object] = {}
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.1)
        except Exception:  # noqa: BLE001 - shutting down
            pass

    def topics(self):
        return sorted([n, list(t)] for n, t in self.node.get_topic_names_and_types())

    def services(self):
        return sorted([n, list(t)] for n, t in self.node.get_service_names_and_types())

    def nodes(self):
        return sorted([n, ns] for n, ns in self.node.get_node_names_and_namespaces()
                      if not n.startswith("_ros2_daemon"))

    def node_info(self, node: str):
        ns, _, name = node.rpartition("/")
        ns = ns or "/"
        if (name, ns) not in self.node.get_node_names_and_namespaces():
            return None
        g = self.node
        return {k: sorted([t, list(ty)] for t, ty in f(name, ns)) for k, f in (
            ("subscribers", g.get_subscriber_names_and_types_by_node),
            ("publishers", g.get_publisher_names_and_types_by_node),
            ("service_servers", g.get_service_names_and_types_by_node),
            ("service_clients", g.get_client_names_and_types_by_node))}

    def param(self, node: str, service: str, fields: dict, timeout: float):
        """One call of ``node``'s parameter service; its response as plain data, or None."""
        from rcl_interfaces import srv

        kinds = {"get_parameters": srv.GetParameters, "set_parameters": srv.SetParameters,
                 "list_parameters": srv.ListParameters}
        srv_type = kinds[service]
        name = f"{node}/{service}"
        with self.lock:
            client = self.clients.get((name, service))
            if client is None:
                client = self.node.create_client(srv_type, name)
                self.clients[(name, service)] = client
        end = time.monotonic() + timeout
        while not client.service_is_ready():
            if time.monotonic() >= end:
                return None
            time.sleep(0.02)
        req = srv_type.Request()
        _fill(req, fields)
        future = client.call_async(req)
        while not future.done():
            if time.monotonic() >= end:
                return None
            time.sleep(0.005)
        return plain(future.result())

    def close(self) -> None:
        """The spin thread ends first, then the executor, the node and the context, in this
        one thread (destroying them under a spinning thread ended the daemon in
        std::terminate once in CI)."""
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def plain(msg):
    """A message as plain data for JSON (dicts in field order, lists; non-finite floats
    stay floats)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ in ("array", "ndarray"):
        return [plain(v) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if hasattr(msg, "item"):
        return msg.item()
    return msg


def _fill(msg, fields) -> None:
    """Set ``msg``'s fields from plain data (nested dicts for sub-messages, lists of dicts
    for sequences of messages)."""
    types = msg.get_fields_and_field_types()
    for key, value in (fields or {}).items():
        if key not in types:
            raise ValueError(f"{type(msg).__name__} has no field {key!r}")
        current = getattr(msg, key)
        if isinstance(value, dict):
            _fill(current, value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            cls = _sequence_class(type(msg), key)
            items = []
            for v in value:
                item = cls()
                _fill(item, v)
                items.append(item)
            setattr(msg, key, items)
        else:
            setattr(msg, key, value)


def _sequence_class(owner, field: str):
    """The message class of the elements of ``owner.field`` (a sequence of messages)."""
    import importlib

    kind = owner.get_fields_and_field_types()[field]   # e.g. sequence<rcl_interfaces/Parameter>
    inner = kind[kind.index("<") + 1:kind.rindex(">")].split(",")[0].strip()
    pkg, name = inner.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class _Handler(socketserver.StreamRequestHandler):
    def handle(self) -> None:
        server = self.server
        server.last_request = time.monotonic()
        server.requests += 1
        try:
            req = json.loads(self.rfile.readline())
            op = req.get("op")
            g = server.graph
            if op == "ping":
                out = {"ok": True, "pid": os.getpid(), "requests": server.requests}
            elif op == "topics":
                out = {"ok": True, "topics": g.topics()}
            elif op == "services":
                out = {"ok": True, "services": g.services()}
            elif op == "nodes":
                out = {"ok": True, "nodes": g.nodes()}
            elif op == "node_info":
                out = {"ok": True, "info": g.node_info(req["node"])}
            elif op == "param":
                out = {"ok": True, "response": g.param(req["node"], req["service"],
                                                       req.get("request") or {},
                                                       float(req.get("timeout", 5.0)))}
            elif op == "stop":
                out = {"ok": True}
                threading.Thread(target=server.shutdown, daemon=True).start()
            else:
                out = {"ok": False, "error": f"unknown op {op!r}"}
        except Exception as exc:  # noqa: BLE001 - one bad request never ends the daemon
            out = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        self.wfile.write((json.dumps(out) + "\n").encode())


class _Server(socketserver.ThreadingMixIn, socketserver.UnixStreamServer):
    daemon_threads = True


def serve(path: Path, idle_exit_s: float) -> int:
    """Serve on ``path`` until idle for ``idle_exit_s``, a stop request or a signal."""
    import fcntl
    import signal

    lock = open(path.with_suffix(".lock"), "w")  # noqa: SIM115 - held for the daemon's life
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        print(f"ros2 daemon: another one serves {path}", flush=True)
        return 0
    try:
        path.unlink()   # a stale socket of a daemon that died
    except FileNotFoundError:
        pass
    server = _Server(str(path), _Handler)
    os.chmod(path, 0o600)
    graph = _Graph()
    server.graph = graph
    server.last_request = time.monotonic()
    server.requests = 0

    def watch_idle() -> None:
        while True:
            time.sleep(min(1.0, idle_exit_s / 4))
            if time.monotonic() - server.last_request > idle_exit_s:
                server.shutdown()
                return

    threading.Thread(target=watch_idle, daemon=True).start()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: threading.Thread(target=server.shutdown,
                                                       daemon=True).start())
    print(f"ros2 daemon (bike shim) pid {os.getpid()} on {path}", flush=True)
    try:
        server.serve_forever(poll_interval=0.2)
    finally:
        server.server_close()
        try:
            path.unlink()
        except FileNotFoundError:
            pass
        graph.close()
        lock.close()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bike_common.ros2_daemon",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--idle-exit", type=float, default=IDLE_EXIT_S, metavar="S",
                    help="end after S seconds without a request (default %(default)s)")
    a = ap.parse_args(argv)
    if not a.idle_exit > 0:
        print("error: --idle-exit must be positive", file=sys.stderr)
        return 2
    return serve(socket_path(), a.idle_exit)


if __name__ == "__main__":
    sys.exit(main())
