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
import re
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from herding_core.scenario import Scenario
from herding_ros.process_env import PARENT_ENV, STACK_SIGNAL
from herding_ros.topics import FRAME_TOPIC
from herding_sim.bag import bag_is_complete, recover_bag
from herding_sim.netns import LabNetwork
from herding_sim.outputs import write_atomic
from herding_sim.progress import SimTime

STACK_WAIT = 0.5  # s a stuck process is given to write them before it is killed
RESOURCE_EVERY = 10.0  # s of wall time between the samples of summary.json's ``resources``
# What faulthandler's watchdog writes as it ends a process (run_node arms it for the DDS teardown,
# process.TEARDOWN_TIMEOUT, after close() has written everything the node owes).
WATCHDOG_MARK = re.compile(rb"Timeout \((\d+:\d\d:\d\d(?:\.\d+)?)\)!")
# Whole mocap frames (herding_msgs/NamedPoseArray) from the simulator to the dogs: one message
# per frame instead of one per body (the per-body topics stay, for the bridges and the bag).
POSES = ("frame", "per_body")  # how the dogs read the mocap
NOMINAL_WAIT = 2.0  # s a frame waits for nominal_player's nominals (dog_node's nominal.wait)


def process_kind(name: str) -> str:
    """What a process of ``Graph`` runs, by the name the launcher gives it: ``dog`` (DOG_controller,
    or dogs_I_J composed), ``bridge`` (DOG_bridge), ``simulator`` (sheep_sim), ``monitor``; any
    other name is its own kind. The one classifier of the CPU and callback figures."""
    if name.endswith("_controller") or name.startswith("dogs_"):
        return "dog"
    if name.endswith("_bridge"):
        return "bridge"
    return {"sheep_sim": "simulator"}.get(name, name)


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
    argv: tuple[str, ...] = ()  # how it was started (a restart starts it so again)


def _teardown_watchdog(log: Path) -> str | None:
    """How long the DDS teardown watchdog waited, if it is what ended the process logging to
    ``log`` (its mark in the log's tail); else None."""
    try:
        with log.open("rb") as fh:
            fh.seek(max(0, log.stat().st_size - 65536))
            marks = WATCHDOG_MARK.findall(fh.read())
    except OSError:
        return None
    return marks[-1].decode() if marks else None


def stop_processes(procs: list[Proc], grace: float, logs: Path | None = None) -> list[str]:
    """SIGINT to each process's group, then ``grace`` seconds for all of them to end; one that
    has not is sent STACK_SIGNAL (its threads' stacks go to its log) and killed. Returns the
    events: which were killed, which left through the DDS teardown watchdog (their logs, in
    ``logs``, say so), and where to read why."""
    events = []
    running = [p for p in procs if p.popen.poll() is None]
    for p in running:
        try:
            os.killpg(p.popen.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.popen.wait(max(0.0, deadline - time.monotonic()))
            if p in running:
                code = p.popen.returncode
                hung = _teardown_watchdog(logs / f"{p.name}.log") if logs is not None else None
                if hung:  # run_node's watchdog: Fast DDS 2.14's teardown deadlock
                    events.append(
                        f"{p.name} stopped, then its DDS teardown hung: its watchdog ended it after {hung} "
                        f"(status {code}; every thread's stack in logs/{p.name}.log)"
                    )
                elif code != 0:
                    events.append(f"{p.name} exited with status {code} as it stopped (logs/{p.name}.log)")
        except subprocess.TimeoutExpired:
            events.append(f"{p.name} did not stop in {grace:g} s: killed (where it was stuck: logs/{p.name}.log)")
            try:  # its threads' stacks into its log (run_node), then the kill
                os.kill(p.popen.pid, STACK_SIGNAL)
                time.sleep(STACK_WAIT)
                os.killpg(p.popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.popen.wait()
    return events


class Graph:
    def __init__(
        self,
        scenario: Scenario,
        scenario_path: Path,
        out: Path,
        clock: str = "lockstep",
        extra_params: dict[str, dict[str, str]] | None = None,
        animate: bool = False,
        overrides: dict[str, object] | None = None,
        compose: int = 0,
        netns: LabNetwork | None = None,
        poses: str = "frame",
        plots: bool = True,
        nominal: Path | None = None,
    ):
        if poses not in POSES:
            raise ValueError(f"poses must be one of {', '.join(POSES)}; got {poses!r}")
        self.poses = poses
        self.animate = animate
        self.plots = plots
        self.netns = netns  # each dog on a host (network namespace) of its own; None: all on this one
        self.compose = compose  # dogs (with their bridges) per process; 0: a process per dog and per bridge
        self.overrides = overrides or {}  # parameters every node takes (mode, max_speed)
        # a planner's nominals (nominal_player) for every dog's robust QP; None: the guard's
        self.nominal = None if nominal is None else Path(nominal).resolve()
        self.s, self.path, self.out, self.clock = scenario, scenario_path.resolve(), out, clock
        self.extra = extra_params or {}
        self.logs = out / "logs"
        self.launched_unix: float | None = None  # when the first process was started (Unix time, s)
        self.logs.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ)
        if "ROS_DOMAIN_ID" not in self.env:
            self.env["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() ^ time.time_ns()).randint(1, 100))
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env["PYTHONUNBUFFERED"] = "1"
        self.env[PARENT_ENV] = str(os.getpid())  # nodes end themselves if this launcher dies
        if netns is not None:
            self.env = netns.env(self.env)
        self.procs: list[Proc] = []
        self.events: list[str] = []
        self.peak_rss_mb: dict[str, float] = {}
        self.cpu_first: tuple[float, dict[str, float]] | None = None  # (sim time, CPU s per process)
        self.cpu_last: tuple[float, dict[str, float]] | None = None
        self.network: dict | None = None  # --netns: the namespaces and the bytes on each link
        # every RESOURCE_EVERY s of wall time: the simulated time, each process's RSS (MB) and CPU
        # (s), and run.mcap's size (summary.json ``resources``: a long run's growth, scripts/bench soak)
        self.resources: dict[str, list] = {"t": [], "wall_s": [], "bag_bytes": []}
        self.rss_series: dict[str, list[float | None]] = {}
        self.cpu_series: dict[str, list[float | None]] = {}
        self._resources_at: float | None = None
        self._wall0 = time.monotonic()

    def sample_memory(self, sim_time: float | None = None) -> None:
        """Peak resident memory of every node process (Linux /proc), MB; and, once frames flow
        (``sim_time`` > 0), the CPU seconds (user + system) of each at the first such sample and
        at the latest, for the CPU each costs per frame (``cpu_per_frame_ms``)."""
        tick = os.sysconf("SC_CLK_TCK")
        cpu: dict[str, float] = {}
        rss: dict[str, float] = {}
        for p in self.procs:
            try:
                for line in Path(f"/proc/{p.popen.pid}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        rss[p.name] = mb = int(line.split()[1]) / 1024.0
                        self.peak_rss_mb[p.name] = max(self.peak_rss_mb.get(p.name, 0.0), mb)
                stat = Path(f"/proc/{p.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
                cpu[p.name] = (int(stat[11]) + int(stat[12])) / tick
            except (OSError, ValueError, IndexError):
                pass
        if sim_time is not None and sim_time > 0 and cpu:
            if self.cpu_first is None:
                self.cpu_first = (sim_time, cpu)
            self.cpu_last = (sim_time, cpu)
            now = time.monotonic()
            if self._resources_at is None or now - self._resources_at >= RESOURCE_EVERY - 0.05:
                self._resources_at = now
                self._sample_resources(sim_time, now, rss, cpu)

    def resources_summary(self) -> dict:
        """summary.json's ``resources``: the samples of ``sample_memory``, every RESOURCE_EVERY s."""
        return {"every_s": RESOURCE_EVERY, **self.resources, "rss_mb": self.rss_series, "cpu_s": self.cpu_series}

    def _sample_resources(self, sim_time: float, now: float, rss: dict[str, float], cpu: dict[str, float]) -> None:
        r = self.resources
        k = len(r["t"])
        r["t"].append(round(sim_time, 3))
        r["wall_s"].append(round(now - self._wall0, 3))
        try:
            r["bag_bytes"].append((self.out / "run.mcap").stat().st_size)
        except OSError:
            r["bag_bytes"].append(None)
        for name in {p.name for p in self.procs}:
            for series, now_value, digits in ((self.rss_series, rss, 1), (self.cpu_series, cpu, 2)):
                column = series.setdefault(name, [None] * k)
                v = now_value.get(name)
                column.append(None if v is None else round(v, digits))

    def cpu_per_frame_ms(self) -> dict[str, float] | None:
        """Each process's CPU (ms) per control frame between the first and the latest sample of
        ``sample_memory`` while frames flowed; None when there were not two such samples."""
        if self.cpu_first is None or self.cpu_last is None or self.cpu_last[0] <= self.cpu_first[0]:
            return None
        (t0, a), (t1, b) = self.cpu_first, self.cpu_last
        frames = (t1 - t0) / self.s.dt
        return {k: round(1e3 * (b[k] - a[k]) / frames, 3) for k in b if k in a and b[k] >= a[k]}  # not a restarted one

    def start(
        self,
        name: str,
        package: str,
        executable: str,
        params: dict[str, object],
        remap: bool = True,
        host: str | None = None,
    ) -> Proc:
        """Start one node process; ``host``: the dog whose network namespace it runs in (--netns)."""
        argv = [str(find_executable(package, executable)), "--ros-args"] + (["-r", f"__node:={name}"] if remap else [])
        if self.netns is not None:
            argv = self.netns.prefix(host) + argv
        for k, v in {**params, **self.extra.get(name, {})}.items():
            argv += ["-p", f"{k}:={v}"]
        proc = Proc(name, self._popen(name, argv, "w"), argv=tuple(argv))
        self.procs.append(proc)
        return proc

    def _popen(self, name: str, argv: list[str], mode: str) -> subprocess.Popen:
        log = (self.logs / f"{name}.log").open(mode)
        return subprocess.Popen(
            argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
        )

    def restart(self, name: str, t: float) -> None:
        """Start a process of the run that has exited again, as it was started (as a respawn
        does); its log goes on in the same file."""
        proc = next(p for p in self.procs if p.name == name)
        if proc.popen.poll() is None:
            self.events.append(f"fault not injected: {name} was still running at t = {t:.2f} s (not started again)")
            return
        with (self.logs / f"{name}.log").open("a") as log:
            log.write(f"--- started again by the launcher at t = {t:.2f} s ---\n")
        proc.popen = self._popen(name, list(proc.argv), "a")
        self.events.append(f"fault injected: {name} started again at t = {t:.2f} s")

    def launch(self) -> None:
        s = self.s
        self.launched_unix = time.time()
        base = {"scenario": self.path, **self.overrides}
        frames = {"frame_topic": FRAME_TOPIC} if self.poses == "frame" else {}
        self.monitor = self.start(
            "monitor",
            "herding_sim",
            "monitor",
            # its pose readers (which the simulator waits for) once the nodes' writers have matched
            # its other readers: less than the simulator's discovery_timeout (30 s)
            {
                **base,
                **frames,
                "out_dir": self.out,
                "animate": str(self.animate).lower(),
                "plots": str(self.plots).lower(),
                "wait_for_writers": 20.0,
                **({"record_nominal": "true"} if self.nominal else {}),
            },
        )
        dogs = [d.name for d in s.dogs]
        # With a planner's nominals, every frame waits for them (lockstep: the graph then equals
        # engine.simulate(nominal=...)); the player listens once the dogs' readers have matched.
        nominal = {"nominal.external": "true", "nominal.wait": NOMINAL_WAIT} if self.nominal else {}
        if self.nominal:
            plays = {**base, **frames, "nominal": self.nominal, "other_readers": 1}  # the monitor records them
            self.start("nominal_player", "herding_sim", "nominal_player", plays)
        for i in range(0, len(dogs) if self.compose else 0, max(self.compose, 1)):
            group = dogs[i : i + self.compose]
            params = {**base, **frames, **nominal, "dogs": ",".join(group), "bridges": "true"}
            self.start(
                f"dogs_{i}_{i + len(group) - 1}", "herding_control", "compose", params, remap=False
            ).essential = False
        for d in s.dogs if not self.compose else ():
            # A dog or bridge that dies is a fault the others survive (issue 6): not essential.
            for suffix, package, exe in (
                ("controller", "herding_control", "dog_node"),
                ("bridge", "herding_control", "unicycle_bridge"),
            ):
                own = {**frames, **nominal} if suffix == "controller" else {}
                params = {**base, **own, "name": d.name}
                self.start(f"{d.name}_{suffix}", package, exe, params, host=d.name).essential = False
        player = 1 if self.nominal else 0
        self.sim = self.start(
            "sheep_sim",
            "herding_sim",
            "sheep_sim",
            {
                **base,
                "clock": self.clock,
                "out_dir": self.out,
                **frames,
                # the monitor on every pose topic, and the dogs there or (with the monitor) on the frames
                # (the nominal player too, on every pose topic or on the frames)
                "expected_subscribers": (1 if frames else len(s.dogs) + 1 + player),
                "expected_frame_subscribers": len(s.dogs) + 1 + player if frames else 0,
                "expected_bridge_subscribers": 1,  # every dog has its bridge, single integrators too
            },
        )

    def died(self) -> list[Proc]:
        """Essential processes that have exited (not the simulator: its end is the run's end)."""
        return [p for p in self.procs if p is not self.sim and p.essential and p.popen.poll() is not None]

    def lost(self) -> list[Proc]:
        """Dog controllers and bridges that have exited: faults the run carries on through."""
        return [p for p in self.procs if not p.essential and p.popen.poll() is not None]

    def stop(self, procs: list[Proc], grace: float) -> None:
        self.events += stop_processes(procs, grace, self.logs)

    def stop_all(self) -> None:
        """Every process started, the monitor last (so that it writes every output); also when
        the launch itself failed part way."""
        monitor = getattr(self, "monitor", None)
        self.stop([p for p in self.procs if p is not monitor], grace=5.0)
        if monitor is not None:
            self.stop([monitor], grace=30.0)


def _sim_time(out: Path) -> float | None:
    try:
        return float((out / "progress").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _progress_t(out: Path) -> float | None:
    """The simulated time sheep_sim last wrote to OUT/progress."""
    try:
        t, _ = (out / "progress").read_text().split()
        return float(t)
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
    faults=None,
    overrides: dict[str, object] | None = None,
    compose: int = 0,
    netns: bool = False,
    netem: str | None = None,
    poses: str = "frame",
    plots: bool = True,
    nominal: Path | None = None,
) -> tuple[int, dict]:
    """Run the whole graph to the end of the scenario. Returns (exit status, summary).

    ``faults`` (``faults.Faults``): injected as node parameters, and kills by this loop at their
    simulated time. ``overrides``: parameters given to every node (``mode``, ``max_speed``), which
    ``scenario`` must already have applied. A dog controller or bridge that exits is recorded and the run goes on.
    ``netns``: each dog on a network namespace of its own, ``netem`` shaping its link (netns.py);
    the namespaces are removed at the end, also on failure (NetnsError when they cannot be made).
    ``poses``: the dogs read whole frames from FRAME_TOPIC ("frame") or a topic per body ("per_body").
    ``plots``: the monitor draws the figures at the end (False: summary, trajectory and bag only).
    ``nominal``: a file of nominal velocities (engine.load_velocities) that nominal_player plays
    to the dogs' robust QPs (robust mode), each frame waiting for them.
    """
    if netns and compose:
        raise ValueError("--netns puts each dog on a host of its own: it does not combine with --compose")
    if netem and not netns:
        raise ValueError("--netem shapes the links of --netns: give both")
    lab = LabNetwork([d.name for d in scenario.dogs], netem) if netns else None
    try:
        code, summary = _run_graph(
            scenario,
            scenario_path,
            out,
            clock,
            timeout,
            extra_params,
            animate,
            faults,
            overrides,
            compose,
            lab,
            poses,
            plots,
            nominal,
        )
    finally:
        if lab is not None:
            lab.close()
    return code, summary


def _run_graph(
    scenario: Scenario,
    scenario_path: Path,
    out: Path,
    clock: str,
    timeout: float | None,
    extra_params: dict | None,
    animate: bool,
    faults,
    overrides: dict[str, object] | None,
    compose: int,
    lab: LabNetwork | None,
    poses: str = "frame",
    plots: bool = True,
    nominal: Path | None = None,
) -> tuple[int, dict]:
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("summary.json", "sim_summary.json", "progress", "hold", "hold.done", "recorded"):
        (out / stale).unlink(missing_ok=True)
    params = {k: dict(v) for k, v in (extra_params or {}).items()}
    if faults:
        for name, ps in faults.node_params(scenario).items():
            params.setdefault(name, {}).update(ps)
    g = Graph(scenario, scenario_path, out, clock, params, animate, overrides, compose, lab, poses, plots, nominal)
    kills = sorted(faults.kill, key=lambda k: k[1]) if faults else []
    restarts = sorted(faults.restart, key=lambda k: k[1]) if faults else []
    reported: set[str] = set()
    wall0 = time.monotonic()
    how = "completed"
    interrupted = False

    def on_signal(signum, _frame):
        nonlocal interrupted
        interrupted = True

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    clock_bar = SimTime(scenario.duration, f"{scenario.name} graph")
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
            if (out / "sim_summary.json").exists():  # it has ended the run; stopped below, once recorded
                break
            t_sim = _sim_time(out)
            if clock == "lockstep":  # the simulator holds the kill's (restart's) frame until it is done
                t_held = _do_held_faults(out, g, kills, restarts, reported)
                t_sim = t_held if t_held is not None else t_sim
            while clock != "lockstep" and kills and t_sim is not None and t_sim >= kills[0][1]:
                name, t_kill = kills.pop(0)
                victim = next(p for p in g.procs if p.name == name)
                if victim.popen.poll() is None:
                    os.killpg(victim.popen.pid, signal.SIGKILL)
                    g.events.append(f"fault injected: SIGKILL to {name} at t = {t_sim:.2f} s (asked for {t_kill:g} s)")
            while clock != "lockstep" and restarts and t_sim is not None and t_sim >= restarts[0][1]:
                name, _t = restarts.pop(0)
                g.restart(name, t_sim)
                reported.discard(name)
            for p in g.lost():
                if p.name not in reported:
                    reported.add(p.name)
                    g.events.append(
                        f"{p.name} exited with status {p.popen.returncode} at t = {t_sim or 0:.2f} s; "
                        "the run goes on without it"
                    )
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
                g.sample_memory(_sim_time(out))
            t_shown = _progress_t(out)
            if t_shown is not None:
                clock_bar(t_shown)
            time.sleep(0.1)
        if how == "completed":
            _wait_for_recorder(out, g, poses == "frame", lambda: interrupted)
    finally:
        g.stop_all()
        if lab is not None:
            g.network = {**lab.describe(), "links": lab.link_bytes()}
        for sig, handler in old.items():
            signal.signal(sig, handler)
        t_shown = _progress_t(out)
        if t_shown is not None:
            clock_bar(t_shown, force=True)
        clock_bar.close()
    summary = _merge(out, scenario, how, g, time.monotonic() - wall0)
    bag = out / "run.mcap"
    if bag.exists() and not bag_is_complete(bag):  # the monitor did not close it (killed)
        summary["bag_recovered"] = recover_bag(bag)
        g.events.append(
            f"run.mcap was not closed by the monitor: recovered ({summary['bag_recovered']['messages']} messages)"
        )
        from herding_sim.outputs import write_summary

        write_summary(out / "summary.json", summary)
    if faults:
        summary["faults"] = faults.describe()
        from herding_sim.outputs import write_summary

        write_summary(out / "summary.json", summary)
    return (0 if how == "completed" else 1), summary


RECORDER_WAIT = 10.0  # s the launcher waits at the end for the monitor to catch up


def _wait_for_recorder(
    out: Path, g: Graph, whole_frames: bool, interrupted: Callable[[], bool], timeout: float = RECORDER_WAIT
) -> None:
    """Before the dogs are stopped: wait until the monitor has recorded each dog's status of the
    frame its last command answered, in lockstep as many statuses as the dog answered frames
    (a status late in coming back after a stall can arrive after newer ones), and, with
    ``whole_frames``, read reliably, the last frame; so that a monitor that fell behind loses
    nothing when the writers' processes end."""
    try:
        sim = json.loads((out / "sim_summary.json").read_text())
    except (OSError, json.JSONDecodeError):
        return
    want = sim.get("last_answers") or {}
    count = sim.get("answers") or {}
    last = sim.get("sim_time")
    deadline = time.monotonic() + timeout
    while True:
        try:
            rec = json.loads((out / "recorded").read_text())
        except (OSError, json.JSONDecodeError):
            rec = {"frame": None, "status": {}, "statuses": {}}
        behind = [d for d, t in want.items() if rec["status"].get(d, -1.0) < t - 1e-6]
        behind += [d for d, n in count.items() if d not in behind and rec.get("statuses", {}).get(d, 0) < n]
        frame_behind = whole_frames and last is not None and (rec["frame"] is None or rec["frame"] < last - 1e-6)
        if (not behind and not frame_behind) or interrupted():
            return
        if time.monotonic() > deadline or g.monitor.popen.poll() is not None:
            what = [f"the status of {', '.join(behind)}"] if behind else []
            what += [f"the frame of t = {last:.2f} s"] if frame_behind else []
            g.events.append(
                f"the monitor had not recorded {' and '.join(what)} {timeout:g} s after the simulator ended"
            )
            return
        time.sleep(0.02)


def _do_held_faults(
    out: Path, g: Graph, kills: list[tuple[str, float]], restarts: list[tuple[str, float]], reported: set[str]
) -> float | None:
    """Lockstep kills and restarts: the simulator holds frame T (out/hold: "T name,+name,...",
    "+" a restart); kill those processes and wait until they are gone, start those again, and
    confirm (out/hold.done). Returns T once done, else None."""
    try:
        stamp, names = (out / "hold").read_text().split()
    except (OSError, ValueError):
        return None
    done = out / "hold.done"
    if done.exists() and done.read_text().split()[:1] == [stamp]:
        return None
    t = float(stamp)
    for name in names.split(","):
        if name.startswith("+"):
            restarts[:] = [k for k in restarts if k[0] != name[1:]]
            g.restart(name[1:], t)
            reported.discard(name[1:])
            continue
        victim = next((p for p in g.procs if p.name == name), None)
        kills[:] = [k for k in kills if k[0] != name]
        if victim is None or victim.popen.poll() is not None:
            continue
        os.killpg(victim.popen.pid, signal.SIGKILL)
        try:
            victim.popen.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        g.events.append(f"fault injected: SIGKILL to {name} at t = {t:.2f} s (the frame of t = {t:.2f} s held for it)")
    write_atomic(done, f"{stamp}\n")
    return t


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
    # frames the simulator published that the monitor's trajectory, breach check and plots lack
    published, seen = sim.get("mocap_frames"), summary.get("frames")
    summary["frames_not_recorded"] = max(0, published - seen) if published is not None and seen is not None else None
    summary["ended"] = how if how != "completed" or summary.get("ended") == "completed" else summary.get("ended")
    summary["launcher_wall_time"] = wall
    # wall s from the launch to frame 0: the processes' start (imports, DDS participants) and discovery
    first = sim.get("first_frame_unix")
    summary["start_up_s"] = round(first - g.launched_unix, 3) if first is not None and g.launched_unix else None
    summary["wall_time"] = summary.get("wall_time", wall)
    summary["events"] = g.events
    summary["processes"] = {p.name: p.popen.returncode for p in g.procs}
    summary["peak_rss_mb"] = {k: round(v, 1) for k, v in g.peak_rss_mb.items()}
    summary["cpu_per_frame_ms"] = g.cpu_per_frame_ms()
    summary["resources"] = g.resources_summary()
    summary["ros_domain_id"] = int(g.env["ROS_DOMAIN_ID"])
    if g.network is not None:
        summary["network"] = g.network
    write_summary(path, summary)
    return summary
