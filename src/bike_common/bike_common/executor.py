"""A single-threaded executor with a short path for subscriptions and timers.

rclpy's :class:`~rclpy.executors.SingleThreadedExecutor` rebuilds its wait set, enters every
handle's context and wraps every callback in a :class:`~rclpy.task.Task` on each wake-up. On the
2-core machines here that is a measurable part of a control-chain hop: one ``spin_once`` with a
message ready took 182-204 us with this short path and 342-386 us with rclpy's, and in graph
rides side by side the plant's actuation latency p99 was 5.14 vs 6.51 ms (docs/decisions.md,
"The lean executor by default").

:class:`LeanExecutor` keeps one wait set per set of entities (rebuilt only when a node gains or
loses an entity), and runs ready timers and subscriptions directly: timers first, then
subscriptions, each in the order the node created them. Everything else — services (the
parameter services), clients, guard conditions of nodes, waitables (QoS event handlers),
coroutine callbacks and tasks — is left ready and handed to the standard executor's own
``spin_once``, so they behave exactly as under rclpy's executor. Exceptions raised by a
callback propagate out of ``spin_once`` as they do there.

Select with ``$BIKE_EXECUTOR`` (``lean``, the default, or ``standard``) in
:func:`bike_common.node.run_node`.
"""

from __future__ import annotations

import inspect
import os
import time
from contextlib import ExitStack

from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

__all__ = ["EXECUTOR_ENV", "EXECUTORS", "LeanExecutor", "executor_kind", "make_executor"]

#: Environment variable naming the executor run_node uses.
EXECUTOR_ENV = "BIKE_EXECUTOR"
EXECUTORS = ("lean", "standard")


def executor_kind(kind: str | None = None) -> str:
    """``kind``, or ``$BIKE_EXECUTOR`` when None, or ``lean`` when that is unset or empty;
    ValueError names the allowed values when it is none of them."""
    kind = (kind if kind is not None else os.environ.get(EXECUTOR_ENV, "")).strip() or "lean"
    if kind not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected one of {', '.join(EXECUTORS)}")
    return kind


def make_executor(kind: str | None = None, context=None) -> SingleThreadedExecutor:
    """A new executor of :func:`executor_kind` ``(kind)``."""
    if executor_kind(kind) == "lean":
        return LeanExecutor(context=context)
    return SingleThreadedExecutor(context=context)


#: what pybind11 raises when a Python exception interrupts its conversion of a C++ value to
#: Python (the message that ``take_message`` hands over)
_MASKED = "Unable to convert call argument"


def take(sub):
    """``sub``'s next message (``take_message``: None when there is none). A SIGINT that
    arrives while pybind11 converts the message raises KeyboardInterrupt inside the
    conversion, and pybind11 reports it as ``RuntimeError: Unable to convert call argument
    '0' to Python object``: that is the interrupt, raised here as one, so that a node stopped
    by SIGINT exits 0 (a CI run saw estimator_node exit 1 with that error at its SIGINT)."""
    try:
        return sub.handle.take_message(sub.msg_type, sub.raw)
    except RuntimeError as exc:
        if _MASKED in str(exc):
            raise KeyboardInterrupt from exc
        raise


def _is_coroutine(cb) -> bool:
    return inspect.iscoroutinefunction(cb)


class _Plan:
    """The entities of the executor's nodes and one wait set sized for them."""

    def __init__(self, executor: LeanExecutor, key):
        self.key = key
        self.subs, self.timers = [], []
        self.clients, self.services, self.guards, self.waitables = [], [], [], []
        self.slow_subs, self.slow_timers = [], []   # coroutine callbacks: standard path
        for node in executor.get_nodes():
            for sub in node.subscriptions:
                (self.slow_subs if _is_coroutine(sub.callback) else self.subs).append(sub)
            for tmr in node.timers:
                (self.slow_timers if _is_coroutine(tmr.callback) else self.timers).append(tmr)
            self.clients.extend(node.clients)
            self.services.extend(node.services)
            self.guards.extend(node.guards)
            self.waitables.extend(node.waitables)
        self.all_subs = self.subs + self.slow_subs
        self.all_timers = self.timers + self.slow_timers
        self.own_guards = [executor._guard, executor._sigint_gc]
        n_events = 0
        extra = {"subscriptions": 0, "guard_conditions": 0, "timers": 0, "clients": 0,
                 "services": 0}
        for w in self.waitables:
            counts = w.get_num_entities()
            for name in extra:
                extra[name] += getattr(counts, f"num_{name}")
            n_events += counts.num_events
        self.wait_set = _rclpy.WaitSet(
            len(self.all_subs) + extra["subscriptions"],
            len(self.guards) + len(self.own_guards) + extra["guard_conditions"],
            len(self.all_timers) + extra["timers"],
            len(self.clients) + extra["clients"],
            len(self.services) + extra["services"],
            n_events, executor.context.handle)
        self.slow_pointers = {s.handle.pointer for s in self.slow_subs}
        self.slow_timer_pointers = {t.handle.pointer for t in self.slow_timers}


class LeanExecutor(SingleThreadedExecutor):
    """SingleThreadedExecutor with the short path of the module docstring.

    ``fallbacks`` counts the wake-ups handed to the standard path (service requests, events,
    tasks); the short path needs none for plain subscriptions and timers.
    """

    #: waitables (QoS event handlers) are put in the wait set at most this often; their events
    #: are level-triggered, so one that fires in between is taken at the next poll
    EVENT_POLL_S = 0.05
    #: entity counts are compared at least this often (besides after every wake-up by the
    #: executor's guard condition, which rclpy triggers whenever a node gains or loses one)
    PLAN_CHECK_S = 1.0

    def __init__(self, *, context=None) -> None:
        super().__init__(context=context)
        self._plan: _Plan | None = None
        self._check_plan = True
        self._next_plan_check = 0.0
        self._next_event_poll = 0.0
        self.fallbacks = 0

    # the entity counts of every node: a change rebuilds the plan (a node that creates a
    # subscription inside a callback, as the recorder does, is seen on the next wake-up)
    def _key(self):
        key = []
        for node in self.get_nodes():
            key.append((id(node), len(list(node.subscriptions)), len(list(node.timers)),
                        len(list(node.clients)), len(list(node.services)),
                        len(list(node.guards)), len(list(node.waitables))))
        return tuple(key)

    def _current_plan(self, now: float) -> _Plan:
        if self._plan is None or self._check_plan or now >= self._next_plan_check:
            self._check_plan = False
            self._next_plan_check = now + self.PLAN_CHECK_S
            key = self._key()
            if self._plan is None or self._plan.key != key:
                self._plan = _Plan(self, key)
        return self._plan

    def _release(self) -> None:
        """Drop the kept wait set (rebuilt on the next wake-up): on shutdown, while the context
        and middleware still exist (left to the interpreter's teardown, it would be destroyed
        in no particular order), and after an entity was destroyed under it."""
        self._plan = None

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self._release()
        return super().shutdown(timeout_sec=timeout_sec)

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._is_shutdown:
            self._release()
            return
        with self._tasks_lock:
            pending = bool(self._tasks)
        if pending:  # tasks (futures, coroutines): the standard path runs them
            self.fallbacks += 1
            super().spin_once(timeout_sec=0)
            return
        # as the standard executor: wait until a callback ran or the timeout passed (a wake-up
        # by the executor's own guard condition, e.g. after add_node, is no work)
        deadline = None
        if timeout_sec is not None and timeout_sec >= 0:
            deadline = time.monotonic() + timeout_sec
        while not self._is_shutdown:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                if self._spin_once_lean(left):
                    return
            except InvalidHandle:   # an entity was destroyed under us: rebuild the plan
                self._release()
            if deadline is not None and time.monotonic() >= deadline:
                return

    @staticmethod
    def _fill(plan: _Plan, ws) -> None:
        """Put the plan's subscriptions, timers, clients, services and guard conditions in
        ``ws`` (emptied first)."""
        ws.clear_entities()
        for sub in plan.all_subs:
            ws.add_subscription(sub.handle)
        for tmr in plan.all_timers:
            ws.add_timer(tmr.handle)
        for cli in plan.clients:
            ws.add_client(cli.handle)
        for srv in plan.services:
            ws.add_service(srv.handle)
        for gc in plan.guards:
            if gc._executor_triggered:   # as the standard executor: re-arm an unhandled one
                gc.trigger()
            ws.add_guard_condition(gc.handle)
        for gc in plan.own_guards:
            ws.add_guard_condition(gc.handle)

    def _spin_once_lean(self, timeout_sec: float | None) -> bool:
        """One wait and the callbacks it made ready; True when any ran (or the standard path
        was given work)."""
        now = time.monotonic()
        plan = self._current_plan(now)
        ws = plan.wait_set
        try:
            self._fill(plan, ws)
        except RuntimeError as exc:
            # an entity destroyed since the plan was made, before the executor's guard
            # condition woke a wait (a client made and destroyed between two spins): rcl says
            # "... argument is null"; the caller rebuilds the plan as for InvalidHandle
            raise InvalidHandle(str(exc)) from exc
        timeout_ns = -1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9)
        slow = False
        poll_events = bool(plan.waitables) and now >= self._next_event_poll
        if plan.waitables and not poll_events:   # wake up for the next event poll at the latest
            left_ns = int((self._next_event_poll - now) * 1e9) + 1
            timeout_ns = left_ns if timeout_ns < 0 else min(timeout_ns, left_ns)
        if poll_events:
            self._next_event_poll = now + self.EVENT_POLL_S
            with ExitStack() as stack:
                for w in plan.waitables:
                    stack.enter_context(w)
                    w.add_to_wait_set(ws)
                ws.wait(timeout_ns)
                for w in plan.waitables:
                    if w.is_ready(ws):
                        slow = True
        else:
            ws.wait(timeout_ns)
        if self._is_shutdown:
            self._release()
            return True
        if not self._context.ok():
            self._release()
            raise ExternalShutdownException()
        worked = False

        if plan.services and ws.get_ready_entities("service"):
            slow = True
        if plan.clients and ws.get_ready_entities("client"):
            slow = True
        ready_guards = ws.get_ready_entities("guard_condition")
        if self._guard is not None and self._guard.handle.pointer in ready_guards:
            self._check_plan = True   # a node gained or lost an entity (or shutdown)
        if plan.guards:
            for gc in plan.guards:
                if gc.handle.pointer in ready_guards:
                    gc._executor_triggered = True   # the standard path re-triggers it
                    slow = True

        ready_timers = ws.get_ready_entities("timer") if plan.all_timers else ()
        if ready_timers:
            for tmr in plan.timers:
                h = tmr.handle
                if h.pointer in ready_timers and h.is_timer_ready():
                    h.call_timer()
                    worked = True
                    tmr.callback()
            if plan.slow_timer_pointers and plan.slow_timer_pointers & set(ready_timers):
                slow = True
        ready_subs = ws.get_ready_entities("subscription") if plan.all_subs else ()
        if ready_subs:
            for sub in plan.subs:
                if sub.handle.pointer in ready_subs:
                    taken = take(sub)
                    if taken is None:
                        continue
                    worked = True
                    if sub._callback_type is Subscription.CallbackType.MessageOnly:
                        sub.callback(taken[0])
                    else:
                        sub.callback(*taken)
            if plan.slow_pointers and plan.slow_pointers & set(ready_subs):
                slow = True
        if slow:
            self.fallbacks += 1
            super().spin_once(timeout_sec=0)
            worked = True
        return worked
