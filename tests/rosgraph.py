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


DOMAINS = 100  # ROS domains 1 .. 100 (their DDS ports stay below Linux's ephemeral range)


def worker_domains() -> range:
    """The ROS domains this pytest process may use: all of them, or under pytest-xdist its worker's
    share, so that tests running side by side never share a domain."""
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    index = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
    share = DOMAINS // max(count, 1)
    return range(1 + index * share, 1 + (index + 1) * share)


def isolated_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a test's ROS processes: a domain of its own, localhost discovery only.

    Domains are spread by the pytest process id and a counter, within this worker's share
    (``worker_domains``), so that concurrent test runs on one machine do not see each other.
    """
    env = dict(os.environ)
    domains = worker_domains()
    domain = domains[(os.getpid() * 7 + next(_counter)) % len(domains)]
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
