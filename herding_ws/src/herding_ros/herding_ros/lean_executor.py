"""LeanExecutor: a single-threaded rclpy executor that costs little per message.

rclpy's SingleThreadedExecutor (7.1.6, Jazzy) builds a new wait set for every callback: it
gathers every entity of every node through callback-group filters, enters each handle in an
ExitStack, allocates an ``rcl_wait_set_t``, and wraps the callback in a Task. It then triggers
its own guard condition twice, so every message costs a second, empty wait as well. Profiled in
a 5 v 5 lockstep run (py-spy), that machinery was about 40 % of a dog process's CPU and more of
the monitor's, on 2 cores shared by 12 processes.

This executor keeps one wait set and the entity lists across waits (rebuilt when rclpy says the
graph of entities changed: a node added or removed, an entity created or destroyed, which all
trigger the executor's guard condition), calls each ready entity's callback directly, and
drains every queued message of a ready subscription in one wake-up. QoS events and service
requests are looked at on a wake-up at most every 20 ms (EVENT_PERIOD), and a process is woken
for them after 100 ms without one (EVENT_IDLE_PERIOD): a parameter request is answered within
100 ms, and the six parameter services of every node are not entered in every wait. It serves
what the herding nodes have: subscriptions (raw or not), timers, guard conditions, services
(the parameter services: ``ros2 param`` keeps working) and QoS event handlers. A subscription
can be looked at only with the events (``poll_only``) or only while its node wants it
(``on_demand``: its node takes the messages itself, ``take_queued``). It refuses, by
name, what it does not serve: clients, tasks and coroutine callbacks (use
SingleThreadedExecutor for those). Ctrl-C and SIGTERM end its spin as they end rclpy's
(KeyboardInterrupt, ExternalShutdownException).
"""

from __future__ import annotations

import inspect
import math
import time
import weakref
from collections.abc import Callable
from typing import Any

from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from rclpy.utilities import timeout_sec_to_nsec
from rclpy.waitable import NumberOfEntities

DRAIN = 64  # messages taken from one subscription per wake-up at most (others get their turn)
# QoS events (liveliness changed, incompatible QoS) and service requests are looked at once per
# EVENT_PERIOD at most, not at every wake-up: each event handler and service costs Python calls
# per wait, and a process can have hundreds (a simulator watching 50 dogs; six parameter
# services per node). They are looked at on a wake-up that a message or a timer brings; a
# process that nothing wakes is woken for them only after EVENT_IDLE_PERIOD, since a wake-up
# costs about as much as a message (a bridge between two frames 50 ms apart woke twice for
# them). A liveliness lapse or a parameter request is then seen at most this much later.
EVENT_PERIOD = 0.02  # s
EVENT_IDLE_PERIOD = 0.1  # s


_POLLED: weakref.WeakSet = weakref.WeakSet()  # subscriptions looked at with the QoS events only


def poll_only(subscription: Subscription) -> Subscription:
    """Enter ``subscription`` in a LeanExecutor's wait set only when the QoS events are looked at
    (every EVENT_PERIOD), not in every wait: for a subscription that is there for its events (a
    liveliness watch, whose topic is never written). A dog watching nine others then waits on
    its two data topics, not on eleven. No effect under another executor."""
    _POLLED.add(subscription)
    return subscription


_WANTED = "_herding_wanted"  # the attribute on_demand gives a subscription


def on_demand(subscription: Subscription, wanted: Callable[[], bool]) -> Subscription:
    """Enter ``subscription`` in a LeanExecutor's wait set only while ``wanted()`` says so: for a
    subscription whose node takes its messages itself when it needs them (``take_queued``), and
    waits for one only now and then. A bridge takes its robot's pose when a setpoint comes,
    instead of being woken for the pose as well (a wake-up costs about as much as a message
    here). Under another executor the subscription is in every wait, as any other. ``wanted``
    is kept on the subscription (it usually refers to the node, which holds the subscription:
    they go together)."""
    setattr(subscription, _WANTED, wanted)
    return subscription


def take_queued(subscription: Subscription, at_most: int = DRAIN) -> int:
    """Run ``subscription``'s callback on each message queued for it now (at most ``at_most``),
    without waiting: what a wake-up for it would do. Returns how many there were."""
    with_info = subscription._callback_type is not Subscription.CallbackType.MessageOnly
    for count in range(at_most):
        taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if taken is None:
            return count
        subscription.callback(*taken) if with_info else subscription.callback(taken[0])
    return at_most


class UnsupportedEntityError(RuntimeError):
    """A node on a LeanExecutor has an entity it does not serve (a client, a task, a coroutine)."""


class _Plan:
    """The entities of the executor's nodes, their handles and a wait set sized for them."""

    def __init__(self, executor: LeanExecutor) -> None:
        self.subs: list[Subscription] = []
        self.polled_subs: list[Subscription] = []  # poll_only
        self.demand_subs: list[tuple[Subscription, Callable[[], bool]]] = []  # on_demand
        self.timers: list[Timer] = []
        self.guards: list[Any] = []
        self.services: list[Any] = []
        self.waitables: list[Any] = []
        for node in executor.get_nodes():
            if list(node.clients):
                names = ", ".join(c.srv_name for c in node.clients)
                raise UnsupportedEntityError(
                    f"LeanExecutor does not serve service clients ({node.get_name()}: {names}); "
                    "use rclpy's SingleThreadedExecutor"
                )
            for sub in node.subscriptions:
                wanted = getattr(sub, _WANTED, None)
                if wanted is not None:
                    self.demand_subs.append((sub, wanted))
                else:
                    (self.polled_subs if sub in _POLLED else self.subs).append(sub)
            self.timers += node.timers
            self.guards += node.guards
            self.services += node.services
            self.waitables += node.waitables
        for entity in [*self.subs, *self.timers, *self.guards, *self.services]:
            callback = getattr(entity, "callback", None)
            if callback is not None and inspect.iscoroutinefunction(callback):
                raise UnsupportedEntityError(f"LeanExecutor does not run coroutine callbacks ({callback!r})")
        self.own_guards = [executor._guard.handle, executor._sigint_gc.handle]
        n = NumberOfEntities(
            len(self.subs) + len(self.polled_subs) + len(self.demand_subs),
            len(self.guards) + len(self.own_guards),
            len(self.timers),
            0,
            len(self.services),
        )
        for w in self.waitables:
            n += w.get_num_entities()
        self.wait_set = _rclpy.WaitSet(
            n.num_subscriptions,
            n.num_guard_conditions,
            n.num_timers,
            n.num_clients,
            n.num_services,
            n.num_events,
            executor.context.handle,
        )
        self.sub_of = {s.handle.pointer: s for s in self.subs + self.polled_subs + [d for d, _ in self.demand_subs]}
        self.timer_of = {t.handle.pointer: t for t in self.timers}
        self.guard_of = {g.handle.pointer: g for g in self.guards}
        self.service_of = {s.handle.pointer: s for s in self.services}
        self.wake_pointer = executor._guard.handle.pointer

    def fill(self, polled: bool = True) -> None:
        """Enter the entities in the wait set; the QoS events and services only when ``polled``."""
        ws = self.wait_set
        ws.clear_entities()
        for s in self.subs:
            ws.add_subscription(s.handle)
        for s, wanted in self.demand_subs:
            if wanted():
                ws.add_subscription(s.handle)
        for t in self.timers:
            ws.add_timer(t.handle)
        for g in self.guards:
            ws.add_guard_condition(g.handle)
        for h in self.own_guards:
            ws.add_guard_condition(h)
        if polled:
            for s in self.polled_subs:
                ws.add_subscription(s.handle)
            for s in self.services:
                ws.add_service(s.handle)
            for w in self.waitables:
                w.add_to_wait_set(ws)


def _charge(account: CallbackAccount, what: str, since: int) -> int:
    """Charge the CPU time since ``since`` (ns) to ``what``; returns now."""
    now = time.thread_time_ns()
    account.add(what, now - since)
    return now


def _run(coroutine) -> None:
    """Run a coroutine that does not wait on anything (a QoS event handler's execute)."""
    try:
        coroutine.send(None)
    except StopIteration:
        return
    coroutine.close()
    raise UnsupportedEntityError("LeanExecutor: a waitable's execute() awaited something; it runs no tasks")


def _entity_name(entity) -> str:
    """What a callback is for, in an account: its topic, its timer's callback, its service."""
    if isinstance(entity, Subscription):
        return f"subscription {entity.topic_name}"
    callback = getattr(entity, "callback", None)
    kind = "timer" if isinstance(entity, Timer) else type(entity).__name__.lower()
    name = getattr(callback, "__qualname__", None) or getattr(entity, "srv_name", None) or repr(callback)
    return f"{kind} {name}"


class CallbackAccount:
    """CPU time (this thread's) and calls per callback and per part of a wake-up: where a
    node process's Python time goes, at the cost of two clock reads a callback."""

    def __init__(self) -> None:
        self.cpu_ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}

    def add(self, what: str, ns: int, calls: int = 1) -> None:
        self.cpu_ns[what] = self.cpu_ns.get(what, 0) + ns
        self.calls[what] = self.calls.get(what, 0) + calls

    def to_dict(self) -> dict:
        order = sorted(self.cpu_ns, key=lambda k: -self.cpu_ns[k])
        return {k: {"cpu_ms": round(self.cpu_ns[k] / 1e6, 3), "calls": self.calls[k]} for k in order}


class LeanExecutor(Executor):
    """Runs callbacks in the thread that calls ``spin``, one wait set kept across waits.
    ``account``: a CallbackAccount to charge each callback's CPU time to (None: no accounting)."""

    def __init__(self, *, context=None, account: CallbackAccount | None = None) -> None:
        super().__init__(context=context)
        self._plan: _Plan | None = None
        self._events_at = -math.inf  # when the QoS events were last in the wait set (monotonic s)
        self.account = account
        # Seconds between the starts of two wake-ups at least (0: none): what arrives meanwhile
        # is taken in one wake-up. For a node that only records (it then reads each message's
        # reception time from its message info, not the clock in its callback).
        self.min_wake_interval = 0.0
        self._woke_at = -math.inf

    def create_task(self, callback: Callable, *args, **kwargs):
        raise UnsupportedEntityError("LeanExecutor runs no tasks; use rclpy's SingleThreadedExecutor")

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait (up to ``timeout_sec``; None: for ever) and run every callback that is ready."""
        if self._is_shutdown:
            return
        plan = self._plan
        if plan is None:
            plan = self._plan = _Plan(self)
        now = time.monotonic()
        if now - self._woke_at < self.min_wake_interval:
            time.sleep(self.min_wake_interval - (now - self._woke_at))
            now = time.monotonic()
        polled = now - self._events_at >= EVENT_PERIOD
        account = self.account
        t0 = time.thread_time_ns() if account is not None else 0
        try:
            plan.fill(polled)
        except (InvalidHandle, _rclpy.RCLError):  # an entity destroyed since the plan was made (by a
            self._plan = None  # callback of the last wake-up): make the plan again
            return
        ws = plan.wait_set
        timeout = timeout_sec_to_nsec(timeout_sec)
        if not polled and (plan.waitables or plan.services or plan.polled_subs):  # wake in time to look again
            left = max(0, int((EVENT_IDLE_PERIOD - (now - self._events_at)) * 1e9))
            timeout = left if timeout < 0 else min(timeout, left)
        if account is not None:
            t1 = time.thread_time_ns()
            account.add("executor: fill the wait set", t1 - t0)
        ws.wait(timeout)
        self._woke_at = time.monotonic()
        if account is not None:
            t2 = time.thread_time_ns()
            account.add("executor: wait", t2 - t1)
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        guards = ws.get_ready_entities("guard_condition")
        if plan.wake_pointer in guards:
            self._plan = None  # entities added or removed: gather them again before the next wait
        ready_waitables, services = [], []
        if polled:
            self._events_at = now
            ready_waitables = [w for w in plan.waitables if w.is_ready(ws)]
            services = ws.get_ready_entities("service")
        timers = ws.get_ready_entities("timer")
        subs = ws.get_ready_entities("subscription")
        if account is not None:
            account.add("executor: ready entities", time.thread_time_ns() - t2)
        try:
            self._dispatch(plan, ready_waitables, timers, subs, guards, services, account)
        except InvalidHandle:  # a callback destroyed an entity that was ready: skip the rest
            self._plan = None

    @staticmethod
    def _dispatch(plan: _Plan, waitables, timers, subs, guards, services, account=None) -> None:
        """The callbacks of one wake-up, in rclpy's order: events, timers, messages, guards, services."""
        t = time.thread_time_ns() if account is not None else 0
        for w in waitables:
            _run(w.execute(w.take_data()))
            if account is not None:
                t = _charge(account, "QoS event", t)
        for p in timers:
            timer = plan.timer_of.get(p)
            if timer is not None and timer.handle.is_timer_ready():
                timer.handle.call_timer()
                timer.callback()
                if account is not None:
                    t = _charge(account, _entity_name(timer), t)
        for p in subs:
            s = plan.sub_of.get(p)
            if s is None:
                continue
            taken = take_queued(s)
            if account is not None and taken:
                now = time.thread_time_ns()
                account.add(_entity_name(s), now - t, taken)
                t = now
        for p in guards:
            g = plan.guard_of.get(p)
            if g is not None and g.callback is not None:
                g.callback()
                if account is not None:
                    t = _charge(account, _entity_name(g), t)
        for p in services:
            srv = plan.service_of.get(p)
            if srv is None:
                continue
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is not None:
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
            if account is not None:
                t = _charge(account, _entity_name(srv), t)

    def spin_once_until_future_complete(self, future, timeout_sec=None) -> None:
        raise UnsupportedEntityError("LeanExecutor runs no futures; use rclpy's SingleThreadedExecutor")
