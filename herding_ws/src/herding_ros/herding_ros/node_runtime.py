"""A node process from start to end (not a ROS lifecycle node): init, build, spin, and a clean end on
SIGINT or SIGTERM or when its launcher dies; profiling on request.
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from herding_ros.lean_executor import CallbackAccount, LeanExecutor
from herding_ros.params import ParameterError
from herding_ros.process_env import (
    CALLBACK_CPU_ENV,
    EXECUTOR_ENV,
    EXECUTORS,
    PARENT_ENV,
    PROFILE_ENV,
    STACK_SIGNAL,
    STOP_SIGNALS,
    TEARDOWN_TIMEOUT,
    exit_later,
)


class HerdingNode(Node):
    """Base of this stack's nodes: ``close`` (called once at the end, however the node ends)
    and ``ended_by``, how it ended when it did not complete ("interrupted" or "launcher_died")."""

    ended_by: str = "interrupted"
    # LeanExecutor.min_wake_interval of the process that spins this node (the largest of its
    # nodes'): a node that only records can take what arrives over a few ms in one wake-up.
    min_wake_interval: float = 0.0

    def close(self) -> None:
        """Release what the node holds (files, bags); called once before the node is destroyed."""


class LauncherGoneError(Exception):
    """The launcher that started this node has died."""


def watch_parent(node: HerdingNode) -> None:
    """End the process cleanly (LauncherGoneError from its spin) once its launcher is gone."""
    pid = os.environ.get(PARENT_ENV)
    if not pid or not pid.isdigit():
        return

    def check() -> None:
        if os.getppid() != int(pid):
            node.get_logger().error(f"the launcher (pid {pid}) is gone: shutting down cleanly")
            node.ended_by = "launcher_died"
            raise LauncherGoneError

    node.create_timer(0.5, check)


def make_executor() -> Executor:
    """The executor of a node process: LeanExecutor, or rclpy's SingleThreadedExecutor when
    HERDING_EXECUTOR=rclpy; any other value is refused by name."""
    which = os.environ.get(EXECUTOR_ENV, "lean") or "lean"
    if which not in EXECUTORS:
        raise ParameterError(
            f"environment variable {EXECUTOR_ENV}: must be one of {', '.join(EXECUTORS)}; got {which!r}"
        )
    if which == "rclpy":
        return SingleThreadedExecutor()
    return LeanExecutor(account=CallbackAccount() if os.environ.get(CALLBACK_CPU_ENV) else None)


@contextmanager
def cpu_profile(name: str):
    """Profile the body in CPU time into $HERDING_PROFILE/NAME.prof, when that is set."""
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        yield
        return
    import cProfile

    profile = cProfile.Profile(time.process_time)
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        os.makedirs(folder, exist_ok=True)
        profile.dump_stats(os.path.join(folder, f"{name}.prof"))


@contextmanager
def callback_account(executor: Executor, name: str):
    """Write the executor's CallbackAccount to $HERDING_CALLBACK_CPU/NAME.callbacks.json at the
    end, with the process's whole CPU time (every thread: DDS's too) beside it."""
    account = getattr(executor, "account", None)
    try:
        yield
    finally:
        folder = os.environ.get(CALLBACK_CPU_ENV)
        if folder and account is not None:
            os.makedirs(folder, exist_ok=True)
            data = {"process_cpu_ms": round(time.process_time() * 1e3, 1), "callbacks": account.to_dict()}
            with open(os.path.join(folder, f"{name}.callbacks.json"), "w") as fh:
                json.dump(data, fh, indent=1)


class StopSignals:
    """SIGINT and SIGTERM end the spin (KeyboardInterrupt, through a guard condition of the node)
    with the ROS context still up, so that each node's close() can still publish: a bridge's stop
    command, the monitor's last scene. rclpy's own handlers (off: ``run_node``) shut every context
    down on the signal, before close() runs, and a bridge stopped by Ctrl-C left its robot on its
    last wheel speeds. Python's handlers run only when the main thread runs Python, not while it
    waits in rcl; the signal's byte on the wakeup fd wakes a thread that triggers the guard.

    Caught from the start of ``run_node``, before the node exists: a signal while the node is being
    built ends the process as cleanly as one while it spins (``attach`` then stops at once), where
    SIGTERM's default action would have killed it."""

    def __init__(self) -> None:
        self.received = threading.Event()
        self.wake: Any = None  # the node's guard condition, once ``attach`` has made it
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        for sig in STOP_SIGNALS:
            signal.signal(sig, lambda *_: None)  # the guard ends the spin; no KeyboardInterrupt mid-callback
        threading.Thread(target=self._take, args=(read_fd,), name="stop-signals", daemon=True).start()

    def _take(self, fd: int) -> None:
        while not set(os.read(fd, 64)) & {int(s) for s in STOP_SIGNALS}:
            pass
        self.received.set()
        if self.wake is not None:
            self.wake.trigger()

    def attach(self, node: Node) -> None:
        """From now on a signal ends ``node``'s spin; one that came already ends it now."""

        def stop() -> None:
            raise KeyboardInterrupt

        self.wake = node.create_guard_condition(stop)
        if self.received.is_set():
            raise KeyboardInterrupt


def run_node(factory: Callable[[], HerdingNode | list[HerdingNode]]) -> None:
    """The whole lifecycle of a process's node (or nodes, on one executor: compose): init,
    build, spin, and a clean end on SIGINT or SIGTERM, or when the launcher that started it dies
    (``PARENT_ENV``).

    A ParameterError at construction ends the process with status 2 and a message naming it.
    SIGUSR1 writes every thread's Python stack to stderr (the launcher sends it to a process
    that has not stopped within its grace, before killing it).
    """
    faulthandler.register(STACK_SIGNAL, all_threads=True)
    stop_signals = StopSignals()
    try:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as e:  # e.g. a params file rcl cannot parse
        print(f"[FATAL] could not start: {e}", file=sys.stderr, flush=True)
        sys.exit(2)
    nodes: list[HerdingNode] = []
    code = 1  # an exception that is none of those below: the status its traceback ends with
    try:
        built = factory()
        nodes = built if isinstance(built, list) else [built]
        watch_parent(nodes[0])
        stop_signals.attach(nodes[0])
        executor = make_executor()
        if isinstance(executor, LeanExecutor):
            executor.min_wake_interval = max(n.min_wake_interval for n in nodes)
        for n in nodes:
            executor.add_node(n)
        with cpu_profile(nodes[0].get_name()), callback_account(executor, nodes[0].get_name()):
            executor.spin()
        code = 0
    except ParameterError as e:
        print(f"[FATAL] {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException, LauncherGoneError):
        code = 0
    except RCLError:
        if rclpy.ok():
            raise
        code = 0  # SIGINT/SIGTERM shut the context down while the executor was building its wait set
    finally:
        for n in nodes:
            n.close()
        # Fast DDS 2.14 can deadlock while its threads process other participants leaving (a
        # receive thread that holds the participant's mutex waits for the event thread, whose
        # liveliness assertion waits for that mutex; upstream eProsima/Fast-DDS#6502), and the
        # destroy calls then block for ever, holding the GIL. close() has already delivered
        # everything the node owes, so past TEARDOWN_TIMEOUT the process leaves without the rest
        # of its teardown, with the status it would have had: faulthandler's watchdog (no GIL
        # needed) first writes every thread's stack, then a C timer ends it (exit_later).
        sys.stdout.flush()
        sys.stderr.flush()
        cancel = exit_later(TEARDOWN_TIMEOUT + 0.05, code)
        faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT, exit=cancel is None)  # no C timer: status 1
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        if cancel is not None:
            cancel()
    sys.exit(code)
