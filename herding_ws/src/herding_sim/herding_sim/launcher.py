"""The multi-process launcher behind `herd run` (no ros2 launch here: it has no wheels).

Starts the monitor, one dog process and one bridge process per dog, and the simulator, each
as its own OS process in its own process group, with logs in DIR/logs. The run gets its own
ROS_DOMAIN_ID unless one is set, and localhost-only discovery unless a range is set. The
simulator waits until the graph is discovered before frame 0. When the simulator finishes,
or on Ctrl-C, or when a node dies, the launcher stops the rest (the monitor last, so that it
writes every output) and merges what happened into DIR/summary.json.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from herding_control.scenario import Scenario


def find_executable(package: str, executable: str) -> Path:
    """lib/PACKAGE/EXECUTABLE under a prefix of AMENT_PREFIX_PATH, as `ros2 run` finds it."""
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        p = Path(prefix) / "lib" / package / executable
        if p.is_file() and os.access(p, os.X_OK):
            return p
    raise FileNotFoundError(
        f"no executable {executable!r} of package {package!r} on AMENT_PREFIX_PATH "
        "(is herding_ws built and sourced? scripts/setup does both)"
    )


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    essential: bool = True


class Graph:
    def __init__(
        self,
        scenario: Scenario,
        scenario_path: Path,
        out: Path,
        clock: str = "lockstep",
        extra_params: dict[str, dict[str, str]] | None = None,
        animate: bool = False,
    ):
        self.animate = animate
        self.s, self.path, self.out, self.clock = scenario, scenario_path.resolve(), out, clock
        self.extra = extra_params or {}
        self.logs = out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ)
        if "ROS_DOMAIN_ID" not in self.env:
            self.env["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ time.time_ns()).randint(1, 100))
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.procs: list[Proc] = []
        self.events: list[str] = []
        self.peak_rss_mb: dict[str, float] = {}

    def sample_memory(self) -> None:
        """Peak resident memory of every node process (Linux /proc), MB."""
        for p in self.procs:
            try:
                for line in Path(f"/proc/{p.popen.pid}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        mb = int(line.split()[1]) / 1024.0
                        self.peak_rss_mb[p.name] = max(self.peak_rss_mb.get(p.name, 0.0), mb)
            except (OSError, ValueError, IndexError):
                pass

    def start(self, name: str, package: str, executable: str, params: dict[str, object]) -> Proc:
        argv = [str(find_executable(package, executable)), "--ros-args", "-r", f"__node:={name}"]
        for k, v in {**params, **self.extra.get(name, {})}.items():
            argv += ["-p", f"{k}:={v}"]
        log = (self.logs / f"{name}.log").open("w")
        p = subprocess.Popen(
            argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
        )
        proc = Proc(name, p)
        self.procs.append(proc)
        return proc

    def launch(self) -> None:
        s = self.s
        base = {"scenario": self.path}
        self.monitor = self.start(
            "monitor", "herding_sim", "monitor", {**base, "out_dir": self.out, "animate": str(self.animate).lower()}
        )
        for d in s.dogs:
            self.start(f"{d.name}_controller", "herding_control", "dog_node", {**base, "name": d.name})
            self.start(f"{d.name}_bridge", "herding_control", "unicycle_bridge", {**base, "name": d.name})
        self.sim = self.start(
            "sheep_sim",
            "herding_sim",
            "sheep_sim",
            {
                **base,
                "clock": self.clock,
                "out_dir": self.out,
                "expected_subscribers": len(s.dogs) + 1,
            },
        )

    def died(self) -> list[Proc]:
        return [p for p in self.procs if p is not self.sim and p.popen.poll() is not None]

    def stop(self, procs: list[Proc], grace: float) -> None:
        for p in procs:
            if p.popen.poll() is None:
                try:
                    os.killpg(p.popen.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for p in procs:
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.events.append(f"{p.name} did not stop in {grace:g} s: killed")
                try:
                    os.killpg(p.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.popen.wait()

    def stop_all(self) -> None:
        others = [p for p in self.procs if p is not self.monitor]
        self.stop(others, grace=5.0)
        self.stop([self.monitor], grace=30.0)


def _progress_line(out: Path, duration: float) -> str | None:
    try:
        t, _ = (out / "progress").read_text().split()
        return f"\r  sim time {float(t):6.2f} / {duration:.2f} s"
    except (OSError, ValueError):
        return None


def run_graph(
    scenario: Scenario,
    scenario_path: Path,
    out: Path,
    clock: str = "lockstep",
    timeout: float | None = None,
    extra_params: dict | None = None,
    animate: bool = False,
) -> tuple[int, dict]:
    """Run the whole graph to the end of the scenario. Returns (exit status, summary)."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "sim_summary.json", "progress"):
        (out / stale).unlink(missing_ok=True)
    g = Graph(scenario, scenario_path, out, clock, extra_params, animate)
    wall0 = time.monotonic()
    how = "completed"
    interrupted = False

    def on_signal(signum, _frame):
        nonlocal interrupted
        interrupted = True

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stderr.isatty()
    limit = timeout if timeout is not None else 120.0 + 50.0 * scenario.duration
    last_sample = 0.0
    try:
        g.launch()
        while True:
            if interrupted:
                how = "interrupted"
                g.events.append("interrupted by the user (SIGINT/SIGTERM)")
                break
            if g.sim.popen.poll() is not None:
                if g.sim.popen.returncode != 0:
                    how = "crashed"
                    g.events.append(f"sheep_sim exited with status {g.sim.popen.returncode}")
                break
            dead = g.died()
            if dead:
                how = "crashed"
                for p in dead:
                    g.events.append(f"{p.name} exited with status {p.popen.returncode} (log: logs/{p.name}.log)")
                break
            if time.monotonic() - wall0 > limit:
                how = "timed_out"
                g.events.append(f"the run took longer than {limit:g} s of wall time")
                break
            if time.monotonic() - last_sample > 1.0:
                last_sample = time.monotonic()
                g.sample_memory()
            if tty:
                line = _progress_line(out, scenario.duration)
                if line:
                    sys.stderr.write(line)
                    sys.stderr.flush()
            time.sleep(0.1)
    finally:
        g.stop_all()
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if tty:
            sys.stderr.write("\n")
    summary = _merge(out, scenario, how, g, time.monotonic() - wall0)
    return (0 if how == "completed" else 1), summary


def _merge(out: Path, scenario: Scenario, how: str, g: Graph, wall: float) -> dict:
    """summary.json: the monitor's, with the simulator's continuous breach check and the end."""
    from herding_sim.outputs import write_summary

    path = out / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        summary = {
            "scenario": scenario.name,
            "controller": scenario.controller,
            "engine": "ros",
            "breached": None,
            "min_h": None,
            "min_zone_clearance": None,
            "dog_path_length": None,
            "sim_time": 0.0,
            "steps": 0,
            "notes": ["the monitor wrote no summary"],
        }
    try:
        sim = json.loads((out / "sim_summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        sim = {}
    if sim.get("min_zone_clearance_continuous") is not None:
        c = sim["min_zone_clearance_continuous"]
        summary["min_zone_clearance_frames"] = summary.get("min_zone_clearance")
        summary["min_zone_clearance"] = min(c, summary.get("min_zone_clearance") or c)
        summary["breached"] = bool(summary["min_zone_clearance"] < 0)
    summary["simulator"] = sim
    summary["ended"] = how if how != "completed" or summary.get("ended") == "completed" else summary.get("ended")
    summary["launcher_wall_time"] = wall
    summary["wall_time"] = summary.get("wall_time", wall)
    summary["events"] = g.events
    summary["processes"] = {p.name: p.popen.returncode for p in g.procs}
    summary["peak_rss_mb"] = {k: round(v, 1) for k, v in g.peak_rss_mb.items()}
    summary["ros_domain_id"] = int(g.env["ROS_DOMAIN_ID"])
    write_summary(path, summary)
    return summary
