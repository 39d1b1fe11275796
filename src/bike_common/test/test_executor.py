"""LeanExecutor: timers and subscriptions on its short path, everything else through rclpy's
standard path, behaving as rclpy's SingleThreadedExecutor does."""

from __future__ import annotations

import subprocess
import time

import pytest

pytestmark = pytest.mark.ros


@pytest.fixture
def rcl(ros_env, monkeypatch):
    import rclpy

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def _spin_until(executor, done, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_timer_and_subscription_callbacks_run_and_messages_arrive_in_order(rcl):
    from std_msgs.msg import Int32

    from bike_common.executor import LeanExecutor

    node = rcl.create_node("lean_test_pubsub")
    got, ticks = [], []
    node.create_subscription(Int32, "/lean_test/n", lambda m: got.append(m.data), 50)
    pub = node.create_publisher(Int32, "/lean_test/n", 50)

    def tick():
        ticks.append(time.monotonic())
        pub.publish(Int32(data=len(ticks)))

    node.create_timer(0.01, tick)
    ex = LeanExecutor()
    ex.add_node(node)
    assert _spin_until(ex, lambda: len(got) >= 30)
    assert got == list(range(1, len(got) + 1))            # none lost, in order
    periods = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
    assert 0.005 < sorted(periods)[len(periods) // 2] < 0.02   # the timer keeps its period
    assert ex.fallbacks == 0    # plain timers and subscriptions never need the standard path
    ex.shutdown()
    node.destroy_node()


def test_parameter_services_and_clients_work_through_the_standard_path(rcl):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from bike_common.executor import LeanExecutor

    server = rcl.create_node("lean_test_server")
    server.declare_parameter("gain", 1.5)
    client_node = rcl.create_node("lean_test_client")
    client = AsyncParameterClient(client_node, "lean_test_server")
    ex = LeanExecutor()
    ex.add_node(server)
    ex.add_node(client_node)
    assert _spin_until(ex, lambda: client.services_are_ready())
    fut = client.set_parameters([Parameter("gain", value=2.5)])
    assert _spin_until(ex, fut.done)
    assert fut.result().results[0].successful
    assert server.get_parameter("gain").value == 2.5
    fut = client.get_parameters(["gain"])
    assert _spin_until(ex, fut.done)
    assert fut.result().values[0].double_value == 2.5
    assert ex.fallbacks > 0
    ex.shutdown()
    client_node.destroy_node()
    server.destroy_node()


def test_a_client_made_and_destroyed_between_spins_leaves_the_executor_spinning(rcl):
    """bike run's orchestrator calls each service with a client of its own and destroys it
    after the answer; the next spin_once must rebuild its wait set rather than hand rcl the
    destroyed client ("client argument is null", seen when the orchestrator moved to this
    executor), and a timer keeps running meanwhile."""
    from std_srvs.srv import Trigger

    from bike_common.executor import LeanExecutor

    node = rcl.create_node("lean_test_clients")
    node.create_service(Trigger, "/lean_test/trigger",
                        lambda req, res: setattr(res, "success", True) or res)
    ticks = []
    node.create_timer(0.01, lambda: ticks.append(1))
    ex = LeanExecutor()
    ex.add_node(node)
    assert _spin_until(ex, lambda: len(ticks) >= 3)
    for _ in range(3):
        cli = node.create_client(Trigger, "/lean_test/trigger")
        ex.spin_once(timeout_sec=0.05)       # the new client enters the executor's plan
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(Trigger.Request())
        assert _spin_until(ex, fut.done) and fut.result().success
        node.destroy_client(cli)
        n = len(ticks)
        assert _spin_until(ex, lambda n=n: len(ticks) > n)   # no RuntimeError from rcl
    ex.shutdown()
    node.destroy_node()


def test_coroutine_callbacks_late_subscriptions_and_callback_exceptions(rcl):
    from std_msgs.msg import Int32

    from bike_common.executor import LeanExecutor

    node = rcl.create_node("lean_test_misc")
    pub = node.create_publisher(Int32, "/lean_test/m", 10)
    seen = {"coro": [], "late": []}

    async def coro_cb(msg):
        seen["coro"].append(msg.data)

    node.create_subscription(Int32, "/lean_test/m", coro_cb, 10)

    def add_late():   # a subscription created inside a callback (as the recorder does)
        if not seen.get("added"):
            seen["added"] = True
            node.create_subscription(Int32, "/lean_test/m",
                                     lambda m: seen["late"].append(m.data), 10)
        pub.publish(Int32(data=7))

    node.create_timer(0.02, add_late)
    ex = LeanExecutor()
    ex.add_node(node)
    assert _spin_until(ex, lambda: seen["coro"] and seen["late"])
    assert set(seen["coro"]) == {7} and set(seen["late"]) == {7}

    def boom(_msg):
        raise RuntimeError("callback failed")

    node.create_subscription(Int32, "/lean_test/boom", boom, 10)
    boom_pub = node.create_publisher(Int32, "/lean_test/boom", 10)
    with pytest.raises(RuntimeError, match="callback failed"):
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            boom_pub.publish(Int32(data=1))
            ex.spin_once(timeout_sec=0.05)
    ex.shutdown()
    node.destroy_node()


def test_idle_wait_honours_the_timeout_and_shutdown_stops_spinning(rcl):
    from bike_common.executor import LeanExecutor

    node = rcl.create_node("lean_test_idle")
    ex = LeanExecutor()
    ex.add_node(node)
    t0 = time.monotonic()
    ex.spin_once(timeout_sec=0.2)
    assert 0.15 < time.monotonic() - t0 < 2.0
    ex.shutdown()
    t0 = time.monotonic()
    ex.spin()                     # returns at once after shutdown
    assert time.monotonic() - t0 < 1.0
    node.destroy_node()


def test_unknown_executor_name_is_refused(ros_env):
    from bike_common.executor import executor_kind

    assert executor_kind("standard") == "standard" and executor_kind("") == "lean"
    with pytest.raises(ValueError, match="lean, standard"):
        executor_kind("fast")
    from bike_common.rosenv import executable

    env = dict(ros_env, BIKE_EXECUTOR="fast")
    r = subprocess.run([executable("bike_sim", "path_publisher")], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "BIKE_EXECUTOR" in r.stderr, (r.returncode, r.stderr)


def test_qos_events_reach_their_callbacks(rcl):
    """QoS event handlers (waitables) are polled every EVENT_POLL_S and run by the standard
    path: an incompatible-QoS pair reports on both sides."""
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int32

    from bike_common.executor import LeanExecutor

    node = rcl.create_node("lean_test_events")
    seen = {"sub": 0, "pub": 0}

    def on_sub(_event):
        seen["sub"] += 1

    def on_pub(_event):
        seen["pub"] += 1

    node.create_subscription(
        Int32, "/lean_test/qos", lambda m: None,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
        event_callbacks=SubscriptionEventCallbacks(incompatible_qos=on_sub))
    node.create_publisher(
        Int32, "/lean_test/qos", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
        event_callbacks=PublisherEventCallbacks(incompatible_qos=on_pub))
    ex = LeanExecutor()
    ex.add_node(node)
    assert _spin_until(ex, lambda: seen["sub"] and seen["pub"]), seen
    assert ex.fallbacks > 0
    ex.shutdown()
    node.destroy_node()


def test_an_interrupt_masked_by_the_message_conversion_is_an_interrupt():
    """pybind11 turns a KeyboardInterrupt raised while it converts a taken message into a
    RuntimeError (what SIGINT at the wrong instant gave in CI); ``take`` raises it as the
    interrupt it was, and lets every other error through unchanged."""
    from types import SimpleNamespace

    from bike_common.executor import take

    def sub_raising(exc):
        def take_message(msg_type, raw):
            raise exc
        return SimpleNamespace(handle=SimpleNamespace(take_message=take_message),
                               msg_type=object, raw=False)

    masked = RuntimeError("Unable to convert call argument '0' to Python object (#define "
                          "PYBIND11_DETAILED_ERROR_MESSAGES or compile in debug mode for "
                          "details)")
    with pytest.raises(KeyboardInterrupt):
        take(sub_raising(masked))
    with pytest.raises(RuntimeError, match="other"):
        take(sub_raising(RuntimeError("other")))
    ok = SimpleNamespace(handle=SimpleNamespace(take_message=lambda t, r: ("msg", "info")),
                         msg_type=object, raw=False)
    assert take(ok) == ("msg", "info")
