"""Test probe (own process): drives can_bridge_node through configure, activate, deactivate,
cleanup with the lifecycle services, recording the wall time of each transition (JSON out)."""

from __future__ import annotations

import json
import sys
import time

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState


def main():
    out = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("lifecycle_probe")
    change = node.create_client(ChangeState, "/can_bridge_node/change_state")
    get = node.create_client(GetState, "/can_bridge_node/get_state")
    res = {"steps": []}
    try:
        if not change.wait_for_service(timeout_sec=20.0):
            res["error"] = "no change_state service"
            return
        get.wait_for_service(timeout_sec=5.0)
        # dwell: how long the node stays in each state (the test counts the heartbeats sent
        # while active), a point of the scenario, not a wait for the node
        for tid, dwell in ((Transition.TRANSITION_CONFIGURE, 0.5),
                           (Transition.TRANSITION_ACTIVATE, 1.0),
                           (Transition.TRANSITION_DEACTIVATE, 0.5),
                           (Transition.TRANSITION_CLEANUP, 0.2)):
            t = time.time()
            fut = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
            ok = fut.result() is not None and fut.result().success
            sfut = get.call_async(GetState.Request())
            rclpy.spin_until_future_complete(node, sfut, timeout_sec=5.0)
            label = sfut.result().current_state.label if sfut.result() else "?"
            res["steps"].append({"transition": tid, "t": t, "t_done": time.time(),
                                 "success": ok, "state": label})
            time.sleep(dwell)
    finally:
        with open(out, "w") as f:
            json.dump(res, f)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
