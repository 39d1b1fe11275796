"""Issue 25 item 7: a node stopped by SIGINT or SIGTERM finishes its shutdown and exits 0,
every time: no SIGSEGV at the stop, and a recorder's file holds every message it counted
(a signal raised inside its write once lost the chunk being closed).

With rclpy's own signal handler a thread of rclpy shut the context down while the main
thread destroyed the node's entities, and a stopped node died of SIGSEGV now and then (the
recorder with an unfinished file, the plant and the estimator in CI). Measured before the fix
with ``python bench/bench_stop_signals.py`` (the old handling is still there behind
``BIKE_SIGNALS=rclpy`` for that comparison): docs/decisions.md, the entry on nodes that
handle their stop signals themselves. Here the nodes that crashed are started several at a
time, in rounds, and stopped together, as the graph's shutdown stops them.
"""

from __future__ import annotations

import signal

import pytest

from bike_common.rosenv import executable

pytestmark = pytest.mark.ros

#: (package, executable, a line its log has once it spins, the line its shutdown prints)
NODES = {
    "estimator_node": ("bike_estimation", "estimator_node", "estimator up",
                       "estimator_node summary"),
    "plant_node": ("bike_sim", "plant_node", "plant on track", "plant_node summary"),
    "recorder": ("bike_bag", "recorder", "recording to", "recorder: finished"),
}
ROUNDS = 2
AT_ONCE = 6
#: every node by SIGINT (what the graph sends), the recorder also by SIGTERM (what docker and
#: systemd send)
CASES = [(n, signal.SIGINT) for n in NODES] + [("recorder", signal.SIGTERM)]


@pytest.mark.parametrize(("node", "sig"), CASES, ids=[f"{n}-{s.name}" for n, s in CASES])
def test_stopped_nodes_finish_their_shutdown_and_exit_zero(procs, ros_env, tmp_path, node,
                                                           sig):
    pkg, exe, up, done = NODES[node]
    codes = []
    for r in range(ROUNDS):
        group = []
        for k in range(AT_ONCE):
            args = [executable(pkg, exe), "--ros-args", "-r", f"__node:={node}_{r}_{k}"]
            if node == "recorder":
                args += ["-p", f"output:={tmp_path / f'r{r}_{k}.mcap'}"]
            group.append(procs.start(f"{node}_{r}_{k}", args, env=ros_env))
        for p in group:
            assert p.wait_for_log(up, timeout=60.0), p.log_text()
        for p in group:
            p.popen.send_signal(sig)
        for p in group:   # one signal each: a second one interrupts a shutdown on purpose
            rc = p.wait_exit(20.0)
            codes.append(rc)
            assert rc == 0, (f"{p.name} exited {rc} after {sig.name} "
                             f"(stop {len(codes)} of {ROUNDS * AT_ONCE})\n{p.log_text()}")
            assert done in p.log_text(), p.log_text()
    assert codes == [0] * ROUNDS * AT_ONCE
    if node == "recorder":   # every message it counted is in the file's chunks
        from mcap.reader import make_reader

        from bike_bag.salvage import scan

        for f in sorted(tmp_path.glob("r*.mcap")):
            with open(f, "rb") as fh:
                counted = make_reader(fh).get_summary().statistics.message_count
            assert scan(f).messages == counted, f


#: a node whose construction takes a while after it said so: a signal lands inside it
SLOW_START = """
import sys, time
from rclpy.node import Node
from bike_common.node import run_node

class Slow(Node):
    def __init__(self):
        super().__init__("slow_start")
        print("building", flush=True)
        time.sleep(1.0)
        print("built", flush=True)

    def on_shutdown(self):
        print("shut down in order", flush=True)

sys.exit(run_node(Slow))
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_node_is_built_still_shuts_it_down(procs, ros_env, sig):
    """A signal that comes while the node's constructor runs is held until the node exists,
    and the node then goes straight to its shutdown (one CI run stopped a recorder just
    after its start-up line: raised inside the constructor, the signal left no node to shut
    down, and the recording was never finished)."""
    import sys

    p = procs.start("slow_start", [sys.executable, "-c", SLOW_START], env=ros_env)
    assert p.wait_for_log("building", timeout=60.0), p.log_text()
    p.popen.send_signal(sig)
    assert p.wait_exit(20.0) == 0, p.log_text()
    text = p.log_text()
    assert "built" in text and "shut down in order" in text, text
