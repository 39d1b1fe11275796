"""CAN bridge benchmark (``bike bench can`` and ``bench/bench_can.py``; no rclpy).

* ``rx_direct``: frames/s of :meth:`BridgeCore.on_message_received` alone (validation, strict
  cantools decode, sample assembly) on a recorded-like stream of valid sensor frames.
* ``rx_virtual_bus``: frames/s end to end through python-can's virtual bus and a Notifier
  (another bus sends as fast as it can; the time until the bridge counted them all).
* ``rx_fuzz``: frames/s on random frames (most rejected early).
* ``watchdog``: latency from the last ENABLED steer frame to the first drive stop frame, from
  the frames' virtual-bus timestamps, with commands at 100 Hz that stop (``trials`` runs).
"""

from __future__ import annotations

import argparse
import itertools
import json
import random
import statistics
import sys
import time

import can

from .bridge_core import BridgeConfig, BridgeCore
from .protocol import Codec

_chan = itertools.count()


def _sensor_stream(codec: Codec, n: int) -> list[can.Message]:
    out = []
    t = 0.0
    for k in itertools.count():
        c = k & 0x0F
        out.append(codec.encode("IMU_GYRO", {"GyroX": 0.01, "GyroY": -0.02, "GyroZ": 0.1},
                                counter=c, timestamp=t))
        out.append(codec.encode("IMU_ACCEL", {"AccelX": 0.1, "AccelY": 0.2, "AccelZ": 9.8},
                                counter=c, timestamp=t))
        out.append(codec.encode("STEER_ENC", {"SteerAngle": 0.01, "SteerRate": 0.1},
                                counter=c, timestamp=t))
        out.append(codec.encode("WHEEL_SPEED", {"WheelRate": 11.0, "WheelAngle": 1.0},
                                counter=c, timestamp=t))
        if k % 5 == 0:
            status = {s.name: 0 for s in codec.message("DRIVER_STATUS").signals}
            status["DriverState"] = "ENABLED"
            out.append(codec.encode("DRIVER_STATUS", status, counter=c, timestamp=t))
        t += 0.01
        if len(out) >= n:
            return out[:n]
    return out


def bench_rx_direct(n: int = 20000) -> dict:
    codec = Codec()
    frames = _sensor_stream(codec, n)
    core = BridgeCore(codec, BridgeConfig(require_driver=False))
    t0 = time.perf_counter()
    for f in frames:
        core.on_message_received(f)
    dt = time.perf_counter() - t0
    assert core.counters["rx_decoded"] == n, core.counters
    return {"frames": n, "frames_per_s": round(n / dt), "us_per_frame": round(1e6 * dt / n, 1)}


def bench_rx_fuzz(n: int = 20000, seed: int = 0) -> dict:
    rng = random.Random(seed)
    ids = [m.frame_id for m in Codec().db.messages]
    frames = [can.Message(arbitration_id=rng.choice(ids) if rng.random() < 0.7
                          else rng.randrange(0x800), is_extended_id=False,
                          data=bytes(rng.randrange(256) for _ in range(rng.randrange(9))))
              for _ in range(n)]
    core = BridgeCore(config=BridgeConfig(require_driver=False))
    t0 = time.perf_counter()
    for f in frames:
        core.on_message_received(f)
    dt = time.perf_counter() - t0
    return {"frames": n, "frames_per_s": round(n / dt), "rejected": core.rejected_total()}


def bench_rx_virtual_bus(n: int = 20000) -> dict:
    codec = Codec()
    frames = _sensor_stream(codec, n)
    ch = f"bench-{next(_chan)}"
    rx_bus = can.Bus(interface="virtual", channel=ch, rx_queue_size=0)
    tx_bus = can.Bus(interface="virtual", channel=ch)
    core = BridgeCore(codec, BridgeConfig(require_driver=False, counter_reset_gap_s=1e9))
    core.start_streaming(rx_bus, thread=False)
    try:
        t0 = time.perf_counter()
        for f in frames:
            tx_bus.send(f)
        deadline = time.monotonic() + 60
        while core.counters["rx_total"] < n and time.monotonic() < deadline:
            time.sleep(0.001)
        dt = time.perf_counter() - t0
    finally:
        core.stop_streaming(send_disable=False)
        rx_bus.shutdown()
        tx_bus.shutdown()
    return {"frames": n, "received": core.counters["rx_total"],
            "decoded": core.counters["rx_decoded"], "frames_per_s": round(n / dt)}


def watchdog_trial(steer_timeout_s: float = 0.05) -> float:
    codec = Codec()
    ch = f"bench-{next(_chan)}"
    bridge_bus = can.Bus(interface="virtual", channel=ch)
    mon = can.Bus(interface="virtual", channel=ch)
    core = BridgeCore(codec, BridgeConfig(require_driver=False,
                                          steer_timeout_s=steer_timeout_s))
    core.start_streaming(bridge_bus)
    try:
        core.command_speed(3.0)
        nxt = time.monotonic()
        for _ in range(10):
            core.command_steer(0.1)
            nxt += 0.01
            time.sleep(max(0.0, nxt - time.monotonic()))
        time.sleep(steer_timeout_s + 0.05)
    finally:
        core.stop_streaming(send_disable=False)
    last = stop = None
    while (m := mon.recv(timeout=0)) is not None:
        v = codec.decode(m)
        name = codec.by_id[m.arbitration_id].name
        if name == "STEER_CMD" and v["SteerEnable"] == "ENABLED":
            last = m.timestamp
        elif name == "DRIVE_CMD" and v["DriveMode"] == "STOP" and stop is None \
                and last is not None:
            stop = m.timestamp
    bridge_bus.shutdown()
    mon.shutdown()
    return stop - last


def bench_watchdog(trials: int = 20) -> dict:
    lat = sorted(watchdog_trial() * 1e3 for _ in range(trials))
    return {"trials": trials, "timeout_ms": 50.0, "median_ms": round(statistics.median(lat), 2),
            "p99_ms": round(lat[min(len(lat) - 1, int(0.99 * len(lat)))], 2),
            "max_ms": round(lat[-1], 2), "min_ms": round(lat[0], 2)}


def run_bench(frames: int = 20000, trials: int = 20) -> dict:
    return {"rx_direct": bench_rx_direct(frames), "rx_fuzz": bench_rx_fuzz(frames),
            "rx_virtual_bus": bench_rx_virtual_bus(frames), "watchdog": bench_watchdog(trials)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_can", description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--json", action="store_true", help="one JSON line")
    a = ap.parse_args(argv)
    res = run_bench(a.frames, a.trials)
    print(json.dumps(res) if a.json else json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
