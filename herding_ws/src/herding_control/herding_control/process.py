"""What a node process reads from its environment, and the signals it answers.

Shared with the launcher, which starts the processes: plain Python, no rclpy.
"""

from __future__ import annotations

import signal

# Set by the launcher (scripts/herd) to its own pid: a node whose launcher is gone (SIGKILL,
# a crash) ends itself cleanly instead of running on as an orphan.
PARENT_ENV = "HERDING_PARENT_PID"


# rclpy's SingleThreadedExecutor in place of LeanExecutor (executor.py), for comparison or to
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


TEARDOWN_TIMEOUT = 3.0  # s the DDS teardown may take at the end before the process leaves without it


STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
