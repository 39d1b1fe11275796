"""Recorder throughput and chunk timing: the highest total rate recorded with zero drops.

For each total rate (msg/s, spread over 12 topics with the graph's QoS mix: 4 best effort
sensor-like, 6 reliable depth 1 control-like, 2 reliable depth 10 status-like; BikeState
payloads of 752 bytes), a publisher process publishes for ``--seconds`` to one recorder
process; the recording is then compared with the published counts. Reported per step: the
achieved publish rate, published / recorded / dropped, the recorder's CPU share, and the
chunk close intervals (from the recorder's exit line and from the file's chunk index).

    python bench/bench_bag.py [--rates 700,1400,2800] [--seconds 4] [--json]

The same file is the publisher process (``--publisher``), so it needs no separate script.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

N_TOPICS = 12


def _publisher(a: argparse.Namespace) -> int:
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from bike_msgs.msg import BikeState

    rclpy.init()
    node = rclpy.create_node("bench_bag_publisher")
    pubs = []
    for i in range(N_TOPICS):
        if i < 4:
            q = qos_profile_sensor_data
        elif i < 10:
            q = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        else:
            q = QoSProfile(depth=10)
        pubs.append(node.create_publisher(BikeState, f"/bench/topic_{i:02d}", q))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs):
        rclpy.spin_once(node, timeout_sec=0.02)
    time.sleep(0.5)
    per_topic_per_tick = a.rate / N_TOPICS / 100.0
    counts = [0] * N_TOPICS
    acc = 0.0
    msg = BikeState()
    t0 = time.monotonic()
    tick = 0
    while True:
        target = t0 + tick * 0.01
        now = time.monotonic()
        if now - t0 >= a.seconds:
            break
        if target > now:
            time.sleep(target - now)
        acc += per_topic_per_tick
        k = int(acc)
        acc -= k
        for _ in range(k):
            for i, p in enumerate(pubs):
                msg.x = float(counts[i])
                p.publish(msg)
                counts[i] += 1
        tick += 1
    wall = time.monotonic() - t0
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    Path(a.out).write_text(json.dumps({"counts": counts, "wall": wall}))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def _step(rate: float, seconds: float, tmp: Path) -> dict:
    from mcap.reader import make_reader

    from bike_common.procs import ProcessGroup
    from bike_common.rosenv import dds_env, executable, pick_domain_id

    env = dds_env(pick_domain_id())
    out = tmp / f"rec_{int(rate)}.mcap"
    pub_out = tmp / f"pub_{int(rate)}.json"
    with ProcessGroup(log_dir=tmp / f"logs_{int(rate)}", env=env) as g:
        rec = g.start("recorder", [executable("bike_bag", "recorder"), "--ros-args", "-p",
                                   f"output:={out}", "-p", "topics_regex:=^/bench/"])
        time.sleep(1.0)
        pub = g.start("publisher", [sys.executable, __file__, "--publisher", "--rate",
                                    str(rate), "--seconds", str(seconds), "--out", pub_out])
        cpu0, t0 = _cpu_seconds(rec.pid), time.monotonic()
        pub.popen.wait(timeout=seconds + 60)
        cpu1, t1 = _cpu_seconds(rec.pid), time.monotonic()
        time.sleep(0.5)
        rec.popen.send_signal(signal.SIGINT)
        rec.popen.wait(timeout=30)
        log = rec.log_text()
    published = json.loads(pub_out.read_text())
    recorded = [0] * N_TOPICS
    starts = []
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_id = {c.id: int(c.topic.rsplit("_", 1)[1]) for c in summary.channels.values()}
        for cid, n in summary.statistics.channel_message_counts.items():
            recorded[by_id[cid]] = n
        starts = sorted(c.message_start_time for c in summary.chunk_indexes)
        spans = [(c.message_end_time - c.message_start_time) / 1e9
                 for c in summary.chunk_indexes]
    gaps = [(b - a) / 1e9 for a, b in zip(starts, starts[1:], strict=False)]
    m = re.search(r"closed at most ([\d.]+) s after", log)
    total_pub = sum(published["counts"])
    return {
        "target_rate": rate,
        "achieved_rate": round(total_pub / published["wall"], 1),
        "published": total_pub,
        "recorded": sum(recorded),
        "dropped": total_pub - sum(recorded),
        "dropped_per_topic": [p - r for p, r in zip(published["counts"], recorded,
                                                     strict=True)],
        "recorder_cpu_share": round((cpu1 - cpu0) / max(1e-9, t1 - t0), 3),
        "chunks": len(starts),
        "chunk_start_interval_max_s": round(max(gaps, default=0.0), 3),
        "chunk_span_max_s": round(max(spans, default=0.0), 3),
        "recorder_max_chunk_age_s": float(m.group(1)) if m else None,
        "file_bytes": out.stat().st_size,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="700,1400,2800",
                    help="total msg/s per step, comma separated")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.publisher:
        return _publisher(a)
    steps = []
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        for rate in [float(r) for r in a.rates.split(",") if r]:
            steps.append(_step(rate, a.seconds, Path(tmp)))
            if not a.json:
                s = steps[-1]
                print(f"{s['target_rate']:7.0f} msg/s target, {s['achieved_rate']:7.1f} "
                      f"achieved: published {s['published']}, recorded {s['recorded']}, "
                      f"dropped {s['dropped']}; recorder CPU {s['recorder_cpu_share']:.0%}; "
                      f"chunk starts <= {s['chunk_start_interval_max_s']} s apart "
                      f"(oldest chunk at close: {s['recorder_max_chunk_age_s']} s)", flush=True)
    zero = [s["achieved_rate"] for s in steps if s["dropped"] == 0]
    result = {"bench": "bag_recorder", "topics": N_TOPICS, "seconds": a.seconds,
              "max_rate_zero_drops": max(zero, default=0.0), "steps": steps}
    if a.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"max rate with zero drops: {result['max_rate_zero_drops']} msg/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
