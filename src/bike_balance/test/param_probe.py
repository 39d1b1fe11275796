"""Test helper process: reads and sets balance_node parameters through its services.

Prints one JSON line: the initial values, the result ({ok, reason}) of each attempted set, and
the final values.
"""

import json

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

NAMES = ["Kp", "Ki", "Kd", "N", "state_timeout_s", "tracking_timeout_s", "trigger"]
ATTEMPTS = [("Kp", 5.0), ("state_timeout_s", 2.0), ("anti_windup", "sometimes"),
            ("trigger", "timer"), ("tracking_timeout_s", 0.5), ("Kp", -80.0)]


def main():
    rclpy.init()
    node = Node("param_probe")
    client = AsyncParameterClient(node, "balance_node")
    out = {}
    if not client.wait_for_services(timeout_sec=20.0):
        print(json.dumps({"error": "no parameter services"}), flush=True)
        return

    def call(fut):
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        return fut.result()

    def values():
        res = call(client.get_parameters(NAMES))
        return {n: parameter_value_to_python(v) for n, v in zip(NAMES, res.values, strict=True)}

    out["initial"] = values()
    for name, value in ATTEMPTS:
        res = call(client.set_parameters([Parameter(name, value=value)]))
        r = res.results[0]
        out[f"{name}={value}"] = {"ok": r.successful, "reason": r.reason}
    out["final"] = values()
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
