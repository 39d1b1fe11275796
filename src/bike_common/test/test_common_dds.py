"""DDS contract: every bike_msgs type crosses process boundaries field-exact, and the nodes'
sockets stay on loopback."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.netcheck import bound_addresses, non_local
from bike_common.rosenv import executable, pick_domain_id, release_domain_id
from bike_common.waiting import wait_until

pytestmark = pytest.mark.ros


def _probe():
    exe = executable("bike_common", "dds_probe")
    assert exe.is_file(), f"{exe} missing: colcon build did not install dds_probe"
    return exe


def test_every_bike_msgs_type_round_trips_field_exact(ros_env, procs):
    echo = procs.start("echo", [_probe(), "echo"], env=ros_env)
    send = procs.start("send", [_probe(), "send", "--seed", "7", "--rounds", "5"], env=ros_env)
    send.popen.wait(timeout=60)
    out = send.log_text().strip().splitlines()
    result = json.loads(out[-1])
    assert result["mismatches"] == []
    assert result["ok"] is True
    assert set(result["types"]) == {"BikeState", "TrackingCommand", "SteerRateCommand",
                                    "MpcStatus", "BalanceStatus", "PlantStatus"}
    assert all(n == 5 for n in result["types"].values())
    assert send.popen.returncode == 0
    assert echo.alive()
    assert echo.stop() == 0


def test_sockets_bound_only_to_loopback_or_wildcard(ros_env, procs):
    echo = procs.start("echo", [_probe(), "echo"], env=ros_env)
    send = procs.start("send", [_probe(), "send", "--rounds", "2", "--hold", "4"], env=ros_env)
    # every socket either process binds while the sender runs (it prints only at the end, so
    # the sockets are sampled until it exits)
    seen = {"echo": set(), "send": set()}

    def sender_done():
        for p in (echo, send):
            try:
                seen[p.name].update(bound_addresses(p.pid))
            except FileNotFoundError:
                pass
        return not send.alive()

    wait_until(sender_done, timeout=30.0, interval=0.1, what="the sender's end")
    assert all(len(seen[n]) >= 2 for n in ("echo", "send")), seen
    send.popen.wait(timeout=30)
    assert json.loads(send.log_text().strip().splitlines()[-1])["ok"] is True
    for name, addrs in seen.items():
        udp = [a for a in addrs if a[0].startswith("udp")]
        assert udp, f"{name} holds no UDP socket: the test would prove nothing"
        assert non_local(addrs) == [], f"{name} bound to a non-loopback address: {addrs}"
    assert any(a[1] == "127.0.0.1" for addrs in seen.values() for a in addrs)


def test_netcheck_flags_an_external_bind():
    assert non_local([("udp", "10.1.2.3", 7400), ("udp", "127.0.0.1", 7410),
                      ("udp", "0.0.0.0", 7411), ("udp6", "::1", 1)]) == [("udp", "10.1.2.3", 7400)]



def test_domain_ids_are_reserved_machine_wide():
    mine = {pick_domain_id() for _ in range(5)}
    assert len(mine) == 5 and all(100 <= d <= 232 for d in mine)
    code = ("import json; from bike_common.rosenv import pick_domain_id; "
            "print(json.dumps([pick_domain_id() for _ in range(20)]))")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env)
    other = set(json.loads(out.stdout))
    assert not (mine & other), "another process got a domain id this one holds"
    for d in mine:
        release_domain_id(d)
