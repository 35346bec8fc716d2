"""LeanExecutor (the node processes' executor) does what rclpy's SingleThreadedExecutor does for
the entities the herding nodes have: every message in order, raw or not, timers, guard
conditions, QoS events, the parameter services; and it refuses what it does not serve."""

import threading
import time

import pytest
import rclpy
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph import isolated_env

from herding_ros.lean_executor import LeanExecutor, UnsupportedEntityError, on_demand, poll_only, take_queued
from herding_ros.qos import liveliness_qos

pytestmark = pytest.mark.ros  # starts DDS participants

RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def contexts():
    """Two participants of a domain of their own: the lean side and the other side."""
    domain = int(isolated_env()["ROS_DOMAIN_ID"])
    made = []
    for _ in range(2):
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain)
        made.append(ctx)
    yield made
    for ctx in made:
        ctx.try_shutdown()


def spin_until(executor, predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        executor.spin_once(timeout_sec=0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def test_messages_timers_guards_and_events_run_as_rclpy_runs_them(contexts):
    lean_ctx, other_ctx = contexts
    node = rclpy.create_node("lean", context=lean_ctx)
    other = rclpy.create_node("other", context=other_ctx)
    ex = LeanExecutor(context=lean_ctx)
    ex.add_node(node)
    got, raw, ticks, guarded, alive, live_got = [], [], [], [], [], []
    node.create_subscription(TwistStamped, "/t", lambda m: got.append(m.twist.linear.x), RELIABLE)
    node.create_subscription(TwistStamped, "/t", raw.append, RELIABLE, raw=True)
    poll_only(  # in the wait set with the events only: its events and its messages still come
        node.create_subscription(
            TwistStamped,
            "/live",
            live_got.append,
            liveliness_qos(1.0),
            event_callbacks=SubscriptionEventCallbacks(liveliness=lambda info: alive.append(info.alive_count)),
        )
    )
    gc = node.create_guard_condition(lambda: guarded.append(len(got)))
    node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    pub = other.create_publisher(TwistStamped, "/t", RELIABLE)
    live_pub = other.create_publisher(TwistStamped, "/live", liveliness_qos(1.0))
    spin_until(ex, lambda: pub.get_subscription_count() == 2 and alive == [1], 10, "matching and liveliness")
    for i in range(150):  # more than one wake-up drains (DRAIN): none is lost, all in order
        m = TwistStamped()
        m.twist.linear.x = float(i)
        pub.publish(m)
    live_pub.publish(TwistStamped())
    spin_until(ex, lambda: len(got) == 150 and len(raw) == 150 and len(live_got) == 1, 10, "151 messages")
    assert got == [float(i) for i in range(150)]
    assert all(isinstance(r, bytes) for r in raw)
    gc.trigger()
    spin_until(ex, lambda: guarded == [150], 5, "the guard condition's callback")
    t0 = len(ticks)
    spin_until(ex, lambda: len(ticks) >= t0 + 5, 5, "five timer ticks")
    other.destroy_publisher(live_pub)  # the writer goes: the reader's liveliness event says so
    spin_until(ex, lambda: alive[-1:] == [0], 10, "the liveliness lost event")
    # an entity made while spinning is served from the next wait on
    late = []
    node.create_subscription(TwistStamped, "/late", late.append, RELIABLE)
    late_pub = other.create_publisher(TwistStamped, "/late", RELIABLE)
    spin_until(ex, lambda: late_pub.get_subscription_count() == 1, 10, "the late subscription")
    late_pub.publish(TwistStamped())
    spin_until(ex, lambda: len(late) == 1, 5, "a message on the late subscription")
    ex.shutdown()


def test_the_parameter_services_answer(contexts):
    """`ros2 param get/set` of a node on a LeanExecutor: its parameter services answer."""
    lean_ctx, other_ctx = contexts
    node = rclpy.create_node("lean_params", context=lean_ctx)
    node.declare_parameter("gain", 1.5)
    ex = LeanExecutor(context=lean_ctx)
    ex.add_node(node)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=serve)
    thread.start()
    try:
        client_node = rclpy.create_node("param_client", context=other_ctx)
        client_ex = SingleThreadedExecutor(context=other_ctx)
        client_ex.add_node(client_node)

        def call(srv_type, name, request):
            cli = client_node.create_client(srv_type, f"/lean_params/{name}")
            assert cli.wait_for_service(timeout_sec=10), name
            future = cli.call_async(request)
            client_ex.spin_until_future_complete(future, timeout_sec=10)
            assert future.done(), name
            return future.result()

        got = call(GetParameters, "get_parameters", GetParameters.Request(names=["gain"]))
        assert got.values[0].double_value == 1.5
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5)
        res = call(
            SetParameters, "set_parameters", SetParameters.Request(parameters=[Parameter(name="gain", value=value)])
        )
        assert res.results[0].successful
    finally:
        stop.set()
        thread.join()
    assert node.get_parameter("gain").value == 2.5
    ex.shutdown()


def test_what_it_does_not_serve_is_refused_by_name(contexts):
    lean_ctx, _ = contexts
    node = rclpy.create_node("lean_refuses", context=lean_ctx)
    node.create_client(GetParameters, "/somewhere/get_parameters")
    ex = LeanExecutor(context=lean_ctx)
    ex.add_node(node)
    with pytest.raises(UnsupportedEntityError, match=r"service clients.*somewhere"):
        ex.spin_once(timeout_sec=0.01)
    with pytest.raises(UnsupportedEntityError, match="tasks"):
        ex.create_task(lambda: None)
    ex.shutdown()


def test_nodes_of_one_process_share_a_liveliness_watch(contexts):
    """Two nodes of one context watch one writer: one subscription between them, and both hear
    it come and go (compose: ten dogs watching 49 others hold 49 subscriptions, not 490)."""
    from std_msgs.msg import Empty

    from herding_ros.subscriptions import watch_liveliness

    lean_ctx, other_ctx = contexts
    a = rclpy.create_node("watcher_a", context=lean_ctx)
    b = rclpy.create_node("watcher_b", context=lean_ctx)
    heard: dict[str, list[bool]] = {"a": [], "b": [], "late": []}
    watch_liveliness(a, Empty, "/dog_9/alive", heard["a"].append, 1.0)
    watch_liveliness(b, Empty, "/dog_9/alive", heard["b"].append, 1.0)
    assert len(list(a.subscriptions)) + len(list(b.subscriptions)) == 1
    ex = LeanExecutor(context=lean_ctx)
    ex.add_node(a)
    ex.add_node(b)
    other = rclpy.create_node("dog_9", context=other_ctx)
    writer = other.create_publisher(Empty, "/dog_9/alive", liveliness_qos(1.0))
    spin_until(ex, lambda: heard["a"] == [True] and heard["b"] == [True], 10, "both to hear the writer alive")
    watch_liveliness(b, Empty, "/dog_9/alive", heard["late"].append, 1.0)
    assert heard["late"] == [True]  # a node that joins later learns the last state at once
    other.destroy_publisher(writer)
    spin_until(ex, lambda: heard["a"][-1:] == heard["b"][-1:] == [False], 10, "both to hear it gone")
    ex.shutdown()


def test_a_callback_that_destroys_an_entity_leaves_the_spin_going(contexts):
    """A timer that destroys itself (and a subscription) from its callback: the next wait is made
    without them, and the other timer keeps running (a stale wait set raised RCLError before)."""
    lean_ctx, _ = contexts
    node = rclpy.create_node("lean", context=lean_ctx)
    ex = LeanExecutor(context=lean_ctx)
    ex.add_node(node)
    once, ticks = [], []
    sub = node.create_subscription(TwistStamped, "/t", lambda _m: None, RELIABLE)

    def last_time():
        once.append(1)
        node.destroy_subscription(sub)
        node.destroy_timer(timer)

    timer = node.create_timer(0.01, last_time)
    node.create_timer(0.01, lambda: ticks.append(1))
    spin_until(ex, lambda: len(ticks) >= 10, 5.0, "ten ticks of the timer that stays")
    assert once == [1]
    assert sub not in list(node.subscriptions) and timer not in list(node.timers)
    node.destroy_node()


def test_a_minimum_wake_interval_takes_what_arrives_meanwhile_in_one_wake_up(contexts):
    """min_wake_interval (the monitor's): messages sent 1 ms apart are all taken, in order, in
    far fewer wake-ups than messages, each with the reception time DDS gave it (the message
    info), not the later time its callback ran; and the account says where the CPU went."""
    from herding_ros.lean_executor import CallbackAccount

    lean_ctx, other_ctx = contexts
    node = rclpy.create_node("recorder", context=lean_ctx)
    other = rclpy.create_node("sender", context=other_ctx)
    account = CallbackAccount()
    ex = LeanExecutor(context=lean_ctx, account=account)
    ex.min_wake_interval = 0.05
    ex.add_node(node)
    got: list[tuple[float, int, int]] = []

    def on_message(m, info) -> None:
        got.append((m.twist.linear.x, info["received_timestamp"], time.time_ns()))

    node.create_subscription(TwistStamped, "/t", on_message, RELIABLE)
    pub = other.create_publisher(TwistStamped, "/t", RELIABLE)
    spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0, "the reader to match")
    n = 40

    def send() -> None:  # while the executor spins
        for i in range(n):
            m = TwistStamped()
            m.twist.linear.x = float(i)
            pub.publish(m)
            time.sleep(0.001)

    waits_before = account.calls.get("executor: wait", 0)
    sender = threading.Thread(target=send)
    sender.start()
    try:
        spin_until(ex, lambda: len(got) == n, 10.0, "every message")
    finally:
        sender.join()
    assert [v for v, _, _ in got] == [float(i) for i in range(n)]
    assert account.calls["executor: wait"] - waits_before <= n // 4
    assert max(taken - received for _, received, taken in got) > 5e6  # taken late, logged as received
    assert account.calls["subscription /t"] == n and account.cpu_ns["subscription /t"] > 0
    node.destroy_node()
    other.destroy_node()


def test_an_on_demand_subscription_wakes_the_executor_only_while_wanted(contexts):
    """on_demand (a bridge's pose): while not wanted, its messages wait in its queue and never
    wake the executor; take_queued runs its callback on each of them, in order; once wanted,
    a message wakes the executor for it as for any subscription."""
    from herding_ros.lean_executor import CallbackAccount

    lean_ctx, other_ctx = contexts
    node = rclpy.create_node("taker", context=lean_ctx)
    other = rclpy.create_node("sender", context=other_ctx)
    account = CallbackAccount()
    ex = LeanExecutor(context=lean_ctx, account=account)
    ex.add_node(node)
    got, want = [], [False]
    sub = on_demand(
        node.create_subscription(TwistStamped, "/t", lambda m: got.append(m.twist.linear.x), RELIABLE),
        lambda: want[0],
    )
    pub = other.create_publisher(TwistStamped, "/t", RELIABLE)
    spin_until(ex, lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 10.0, "a match")

    def send(x: float) -> None:
        m = TwistStamped()
        m.twist.linear.x = x
        pub.publish(m)

    for i in range(3):
        send(float(i))
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    assert got == [] and "subscription /t" not in account.calls
    assert take_queued(sub) == 3 and got == [0.0, 1.0, 2.0]
    assert take_queued(sub) == 0
    want[0] = True
    send(3.0)
    spin_until(ex, lambda: got[-1] == 3.0, 5.0, "the message once wanted")
    assert account.calls["subscription /t"] == 1
    node.destroy_node()
    other.destroy_node()
