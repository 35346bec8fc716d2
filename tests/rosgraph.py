"""Helpers for tests that start DDS participants: an isolated domain, and processes that the
test always ends (each in its own process group), also when the test fails."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

_counter = itertools.count()


def isolated_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a test's ROS processes: a domain of its own, localhost discovery only.

    Domains are spread by the pytest process id and a counter so that concurrent test runs on
    one machine do not see each other.
    """
    env = dict(os.environ)
    domain = 1 + (os.getpid() * 7 + next(_counter)) % 100
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    if extra:
        env.update(extra)
    return env


class Processes:
    """Started processes, each in its own session (process group); ``stop`` ends them all."""

    def __init__(self, env: dict[str, str], logdir: Path):
        self.env, self.logdir = env, logdir
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        out = (self.logdir / f"{name}.log").open("w")
        p = subprocess.Popen(argv, env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append((name, p))
        return p

    def python(self, name: str, code: str, *args: str) -> subprocess.Popen:
        return self.start(name, [sys.executable, "-c", code, *args])

    def log(self, name: str) -> str:
        return (self.logdir / f"{name}.log").read_text()

    def stop(self, grace: float = 5.0) -> None:
        for _, p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        deadline = time.monotonic() + grace
        for _, p in self.procs:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for _, p in self.procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


@contextmanager
def ros_processes(tmp_path: Path, extra_env: dict[str, str] | None = None):
    procs = Processes(isolated_env(extra_env), tmp_path)
    try:
        yield procs
    finally:
        procs.stop()


def wait_for(predicate, timeout: float, what: str, interval: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
