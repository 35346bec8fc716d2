"""What a node process reads from its environment, and the signals it answers.

Shared with the launcher, which starts the processes: plain Python, no rclpy.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import signal
from collections.abc import Callable

# Set by the launcher (scripts/herd) to its own pid: a node whose launcher is gone (SIGKILL,
# a crash) ends itself cleanly instead of running on as an orphan.
PARENT_ENV = "HERDING_PARENT_PID"


# rclpy's SingleThreadedExecutor in place of LeanExecutor (lean_executor.py), for comparison or to
# rule it out: HERDING_EXECUTOR=rclpy.
EXECUTOR_ENV = "HERDING_EXECUTOR"


EXECUTORS = ("lean", "rclpy")


# A folder: each node process writes there a cProfile of its spin in CPU time (process_time, so
# that a wait or a preemption does not count), NODE.prof, read with `python -m pstats`.
PROFILE_ENV = "HERDING_PROFILE"


# A folder: each node process on a LeanExecutor writes there NODE.callbacks.json, the CPU time
# (its executor thread's) and the calls of each callback and each part of a wake-up. Unlike a
# cProfile, it adds two clock reads a callback, so the figures stand as they are.
CALLBACK_CPU_ENV = "HERDING_CALLBACK_CPU"


STACK_SIGNAL = signal.SIGUSR1  # a node process writes its threads' stacks to stderr on it


# s the DDS teardown may take at the end before the process leaves without it (run_node): a normal
# one takes a small fraction of it, and a bridge's stop (1 s at most to be acknowledged) and its
# teardown together stay within 2 s of the signal
TEARDOWN_TIMEOUT = 1.0


STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class _SigevThread(ctypes.Structure):
    _fields_ = [("function", ctypes.c_void_p), ("attribute", ctypes.c_void_p)]


class _SigevUnion(ctypes.Union):
    _fields_ = [("pad", ctypes.c_int * 12), ("thread", _SigevThread)]


class _Sigevent(ctypes.Structure):  # struct sigevent (Linux: 64 bytes)
    _fields_ = [("value", ctypes.c_void_p), ("signo", ctypes.c_int), ("notify", ctypes.c_int), ("un", _SigevUnion)]


class _Timespec(ctypes.Structure):
    _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("interval", _Timespec), ("value", _Timespec)]


_SIGEV_THREAD, _CLOCK_MONOTONIC = 2, 1


def exit_later(seconds: float, code: int) -> Callable[[], None] | None:
    """End the process with status ``code`` after ``seconds``, unless the returned function is
    called first; None where the C library has no POSIX timers (then nothing is armed).

    The timer calls libc's ``_exit(code)`` from a thread of the C library's own (SIGEV_THREAD), so
    it fires while the main thread is blocked in C holding the GIL, where no Python thread or
    signal handler can run: what Fast DDS's teardown deadlock does (run_node). faulthandler's own
    watchdog could end such a process too, but only with status 1.
    """
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        create, settime, delete = libc.timer_create, libc.timer_settime, libc.timer_delete
    except (OSError, AttributeError):
        return None
    ev = _Sigevent()
    ev.notify = _SIGEV_THREAD
    ev.value = code  # union sigval: sival_int, the argument _exit gets
    ev.un.thread.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
    timer = ctypes.c_void_p()
    if create(_CLOCK_MONOTONIC, ctypes.byref(ev), ctypes.byref(timer)) != 0:
        return None
    whole = int(seconds)
    when = _Itimerspec(_Timespec(0, 0), _Timespec(whole, int((seconds - whole) * 1e9)))
    if settime(timer, 0, ctypes.byref(when), None) != 0:
        delete(timer)
        return None
    return lambda: delete(timer)
