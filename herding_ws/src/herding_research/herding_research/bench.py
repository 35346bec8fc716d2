#!/usr/bin/env python3
"""Benchmarks of the herding stack. Figures are printed and written to bench/results.json.

- core: one control step's compute time per controller (rows + solve), n = m = 2 .. 50;
  Algorithm 1's rounds cold against warm start; the paper's step rule against 'accelerated';
  proxsuite against quadprog on the same QPs (time and agreement).
- graph: the multi-process ROS 2 graph in lockstep for 2 v 2, 5 v 5, 10 v 10 and each
  controller: frames per second of wall time, frame-to-last-setpoint latency (p50, p99),
  dual rounds per step and wall time per round, peak memory per dog process.
- transport: where a lockstep frame's CPU goes: the same run with rclpy's executor or
  LeanExecutor, and the dogs reading a pose topic per body or one frame message; CPU ms per
  frame per kind of process (dog, bridge, simulator, monitor).
- callbacks: the same per callback (HERDING_CALLBACK_CPU), 5 v 5 one_to_one, lockstep and
  realtime 20 Hz: each callback's CPU and calls a frame, beside each process's whole CPU.
- dual_qos: approach 2's rounds reliable (the default) against best effort (dual.reliability),
  5 v 5 lockstep: frames/s and CPU a frame beside each QoS's bare all-to-all round.
- realtime: 20 Hz of wall time for 60 s per controller; scale: past 10 dogs, composed.
- sparse: approach 2 on ring and path graphs (rounds to eq. (12), relay against the paper's
  rule), under message loss, on range-limited graphs, and with each dog on a network
  namespace of its own at 20 Hz realtime (root).
- live: what serving the run to a Foxglove client costs it.
- predict: the predictive guard (robust.predict) through the graph at 20 Hz realtime: each
  dog's whole step at p50 / p99 beside the same step in-process.
- soak: 5 v 5 through the graph at 20 Hz realtime for --minutes (30), the herd's goal moved
  every --goal-every s: RSS and CPU per process, missed commands, the bag's size and whether it
  reads (herding_research/soak.py).
Speed goals are read off these figures; no test asserts them.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from herding_core.registry import distributed
from herding_research.bench_scenarios import make_robust, nvn_scenario
from herding_research.paths import ROOT

CONTROLLERS = ("centralized", "one_to_one", "dual_subgradient")


def pct(x, q) -> float:
    return float(np.percentile(x, q)) if len(x) else float("nan")


# --------------------------------------------------------------------------------------
def bench_solvers(sizes, repeats: int) -> dict:
    """eq. (12) with proxsuite (the stack's CentralizedQP, warm-started) against quadprog on the
    same QPs, taken from closed-loop states: time per solve and agreement of the answers."""
    import quadprog

    from herding_core.engine import simulate
    from herding_core.herding import HerdingController
    from herding_core.qp import QPForm, QPStatus, SlackQP
    from herding_core.scenario import parse_scenario

    out = {}
    print("\n== eq. (12): proxsuite (warm-started, as the stack runs it) v quadprog, same QPs ==")
    print(f"{'n=m':>5} {'QPs':>5} {'proxsuite us':>13} {'quadprog us':>12} {'ratio':>6} {'max rel. diff':>14}")
    for n in sizes:
        s = parse_scenario(nvn_scenario(n, "centralized", 3.0))
        run = simulate(s)
        ctrl = HerdingController(s)
        rows = [ctrl.rows(x_S, x_D).normalized() for x_S, x_D in zip(run.x_S, run.x_D, strict=True)][:repeats]
        qp = SlackQP(QPForm())  # eq. (12) as the centralized controller solves it
        t_p, t_q, diff = [], [], []
        for r in rows:
            t0 = time.perf_counter()
            res = qp.solve(r.A_C, r.b)
            t_p.append((time.perf_counter() - t0) * 1e6)
            G = 2.0 * np.eye(2 * n)
            t0 = time.perf_counter()
            try:
                x = quadprog.solve_qp(G, np.zeros(2 * n), -r.A_C.T, -r.b, 0)[0]
            except ValueError:  # quadprog: "constraints are inconsistent, no solution"
                x = None
            t_q.append((time.perf_counter() - t0) * 1e6)
            if x is not None and res.status == QPStatus.SOLVED:
                diff.append(np.max(np.abs(x - res.u.ravel())) / max(1.0, np.max(np.abs(x))))
        row = {
            "qps": len(rows),
            "proxsuite_median_us": pct(t_p, 50),
            "quadprog_median_us": pct(t_q, 50),
            "max_rel_diff": float(max(diff)) if diff else None,
        }
        out[f"{n}v{n}"] = row
        ratio = row["proxsuite_median_us"] / row["quadprog_median_us"]
        d = f"{row['max_rel_diff']:.1e}" if row["max_rel_diff"] is not None else "-"
        print(
            f"{n:>5} {len(rows):>5} {row['proxsuite_median_us']:>13.0f} {row['quadprog_median_us']:>12.0f} "
            f"{ratio:>6.2f} {d:>14}"
        )
    return out


def rounds_to(rows, W, step, ref, msgs0, K) -> dict[float, int]:
    """Rounds of Algorithm 1 until |u - u*| <= tol |u*| for tol = 1e-2, 1e-3 (K when never)."""
    from herding_core.dual_subgradient import DualAgent, solve_dual
    from herding_core.scenario import DualSettings

    n = rows.A.shape[1]
    settings = DualSettings(K_max=K, tol=0.0, step=step)
    agent = DualAgent(range(n), n, settings)
    agent.warm = None if msgs0 is None else msgs0.copy()
    scale = max(np.linalg.norm(ref), 1e-9)
    hit = {1e-2: K, 1e-3: K}

    def on_round(u: np.ndarray) -> bool:
        err = np.linalg.norm(u - ref) / scale
        for tol in hit:
            if hit[tol] == K and err <= tol:
                hit[tol] = agent.round
        return err <= 1e-3

    agent.on_round = on_round
    solve_dual(rows.normalized(), W, settings, agent=agent)
    return hit


def fmt_rounds(r: float, cap: int) -> str:
    return f">{cap}" if r >= cap else f"{r:.0f}"


def bench_dual_rounds() -> dict:
    """Rounds of Algorithm 1 until its command is within 1e-2 / 1e-3 of eq. (12)'s, cold and warm."""
    from herding_core.dual_subgradient import DualAgent, solve_dual
    from herding_core.engine import simulate
    from herding_core.graph import consensus_weights, graph_adjacency
    from herding_core.herding import HerdingController
    from herding_core.qp import QPForm, SlackQP
    from herding_core.scenario import DualSettings, parse_scenario

    out = {}
    print("\n== Algorithm 1: rounds until the command is within tol (relative) of eq. (12)'s ==")
    print("   (states of a closed-loop run where the command is not zero; cold: multipliers from zero;")
    print("    warm: from the previous control step's final multipliers)")
    print(f"{'n=m':>5} {'step':>12} {'tol':>7} {'cold rounds':>12} {'warm rounds':>12} {'warm/cold':>9}")
    K = 20000
    for n in (2, 5, 10):
        s = parse_scenario(nvn_scenario(n, "centralized", 5.0))
        W = consensus_weights(graph_adjacency(s))
        # States the closed loop passes through, where eq. (12)'s answer is not zero.
        run = simulate(s)
        ctrl = HerdingController(s)
        active = [k for k in range(1, len(run.u_cmd)) if np.linalg.norm(run.u_cmd[k]) > 0.05]
        picks = active[:: max(1, len(active) // 6)][:6]
        for step in ("diminishing", "accelerated"):
            cold = {1e-2: [], 1e-3: []}
            warm = {1e-2: [], 1e-3: []}
            for k in picks:
                prev = ctrl.rows(run.x_S[k - 1], run.x_D[k - 1])
                rows = ctrl.rows(run.x_S[k], run.x_D[k])
                rn = rows.normalized()
                ref = SlackQP(QPForm()).solve(rn.A_C, rn.b).u
                d = DualAgent(range(n), n, DualSettings(K_max=K, tol=0.0, step=step))
                solve_dual(prev.normalized(), W, d.settings, agent=d)
                for store, start in ((warm, d.warm), (cold, None)):
                    hit = rounds_to(rows, W, step, ref, start, K)
                    for tol in store:
                        store[tol].append(hit[tol])
            for tol in (1e-2, 1e-3):
                row = {"cold_median": pct(cold[tol], 50), "warm_median": pct(warm[tol], 50), "cap": K}
                out[f"dual/{n}v{n}/{step}/tol={tol:g}"] = row
                print(
                    f"{n:>5} {step:>12} {tol:>7g} {fmt_rounds(row['cold_median'], K):>12} "
                    f"{fmt_rounds(row['warm_median'], K):>12} "
                    f"{row['warm_median'] / max(row['cold_median'], 1):>9.2f}"
                )
    return out


def bench_core(sizes, repeats: int) -> dict:
    """One control step, faithful and robust mode (dogs 0.8 m/s, sheep 0.2 m/s), same states."""
    from herding_core.herding import HerdingController
    from herding_core.scenario import parse_scenario

    out = {}
    print("\n== core: one control step (rows + solve), microseconds; robust: dogs 0.8, sheep 0.2 m/s ==")
    print(
        f"{'n=m':>5} {'controller':>17} {'faithful med':>13} {'p99':>8} {'rounds':>7} "
        f"{'robust med':>11} {'p99':>8} {'rounds':>7} {'robust/faithful':>16}"
    )
    for n in sizes:
        for c in CONTROLLERS:
            rows = {}
            for mode in ("faithful", "robust"):
                data = nvn_scenario(n, c, 1.0)
                if mode == "robust":
                    make_robust(data)
                s = parse_scenario(data)
                ctrl = HerdingController(s)
                rng = np.random.default_rng(1)  # the same states for both modes
                x_S, x_D = s.x_S0.copy(), s.x_D0.copy()
                times, rounds = [], []
                for _ in range(repeats):
                    x_S += rng.normal(scale=0.002, size=x_S.shape)
                    x_D += rng.normal(scale=0.002, size=x_D.shape)
                    t0 = time.perf_counter()
                    cmds, _ = ctrl.step(x_S, x_D, np.zeros_like(x_D))
                    times.append((time.perf_counter() - t0) * 1e6)
                    rounds.append(cmds[0].iterations)
                rows[mode] = {"median_us": pct(times, 50), "p99_us": pct(times, 99), "rounds_median": pct(rounds, 50)}
                out[f"{n}v{n}/{c}" + ("" if mode == "faithful" else "/robust")] = rows[mode]
            f, r = rows["faithful"], rows["robust"]
            print(
                f"{n:>5} {c:>17} {f['median_us']:>13.0f} {f['p99_us']:>8.0f} {f['rounds_median']:>7.0f} "
                f"{r['median_us']:>11.0f} {r['p99_us']:>8.0f} {r['rounds_median']:>7.0f} "
                f"{r['median_us'] / f['median_us']:>16.2f}"
            )

    out.update(bench_dual_rounds())
    return out


# --------------------------------------------------------------------------------------
def bag_frames(path: Path) -> tuple[list[tuple[int, int, int]], int]:
    """Per frame, in stamp order: its stamp, when the monitor received its first pose and its
    last dog setpoint (ns of wall time); and the number of dogs whose setpoints were recorded."""
    from mcap.reader import make_reader

    pose_first: dict[int, int] = {}
    setpoint_last: dict[int, int] = {}
    n_dogs = set()
    with path.open("rb") as fh:
        reader = make_reader(fh)
        for _schema, channel, message in reader.iter_messages():
            key = message.publish_time  # the header stamp: the frame answered
            if channel.topic.endswith("/pose"):
                pose_first[key] = min(pose_first.get(key, message.log_time), message.log_time)
            elif channel.topic.endswith("/velocity_setpoint"):
                n_dogs.add(channel.topic)
                setpoint_last[key] = max(setpoint_last.get(key, 0), message.log_time)
    frames = [(k, pose_first[k], setpoint_last[k]) for k in sorted(pose_first) if k in setpoint_last]
    return frames, len(n_dogs)


def cpu_fields(summary: dict) -> dict:
    """A run's CPU (ms) a frame of each process, from /proc while frames flowed (the launcher's
    cpu_per_frame_ms), and in all: against cores x frame time, how CPU-bound the run is."""
    cpu = summary.get("cpu_per_frame_ms")
    return {"cpu_ms_per_frame": cpu, "total_cpu_ms_per_frame": sum((cpu or {}).values()) or None}


def round_cost(path: Path) -> dict | None:
    """Approach 2's rounds from a run's bag: every DogStatus's step time against its rounds, fitted
    with a line, step = fixed + rounds x round. The slope is what a round costs, the intercept what a
    step costs besides its rounds (the problem, Algorithm 1's start, the command); the step time
    over the rounds (``dual_ms_per_round``) mixes the two where steps take few rounds."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rounds, ms = [], []
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _s, _ch, _m, st in reader.iter_decoded_messages(topics=["/herding/status"]):
            if st.iterations > 0:
                rounds.append(st.iterations)
                ms.append(st.solve_time * 1e3)
    if len(set(rounds)) < 2:
        return None  # every step took the same number of rounds: no slope to fit
    slope, fixed = np.polyfit(rounds, ms, 1)
    return {"round_ms": float(slope), "fixed_ms": float(fixed), "steps": len(rounds), "rounds_max": max(rounds)}


def steady_rate(frames: list[tuple[int, int, int]]) -> tuple[float, float]:
    """Frames per second once frame 0 is answered (the start: every dog's first step, and its
    wait until DDS has reported every other dog alive, up to one liveliness announcement
    period), and frame 0's own frame-to-last-setpoint time (ms)."""
    if len(frames) < 2:
        return float("nan"), float("nan")
    first_answered, last_answered = frames[0][2], frames[-1][2]
    rate = (len(frames) - 1) / ((last_answered - first_answered) * 1e-9) if last_answered > first_answered else np.nan
    return float(rate), (frames[0][2] - frames[0][1]) / 1e6


PONG = r"""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from geometry_msgs.msg import PoseStamped
rclpy.init()
n = Node("pong")
pub = n.create_publisher(PoseStamped, "/bench/pong", 10)
n.create_subscription(PoseStamped, "/bench/ping", pub.publish, 10)
try:
    rclpy.spin(n)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def bench_floor(samples: int = 500) -> dict:
    """The floor of any graph figure: a PoseStamped round trip between two rclpy processes
    (SingleThreadedExecutor), on this machine, now."""
    import subprocess

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node

    env = dict(os.environ, ROS_DOMAIN_ID=str(90 + os.getpid() % 10), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    pong = subprocess.Popen([sys.executable, "-c", PONG], env=env, start_new_session=True)
    old = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({k: env[k] for k in old})
    rtt: list[float] = []
    try:
        rclpy.init()
        node = Node("ping")
        got: list[float] = []
        pub = node.create_publisher(PoseStamped, "/bench/ping", 10)
        node.create_subscription(PoseStamped, "/bench/pong", lambda _m: got.append(time.perf_counter()), 10)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() < 1 or node.count_publishers("/bench/pong") < 1:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError("the pong process did not come up")
        time.sleep(0.5)
        for i in range(samples + 20):
            got.clear()
            t0 = time.perf_counter()
            pub.publish(PoseStamped())
            while not got and time.perf_counter() - t0 < 1.0:
                rclpy.spin_once(node, timeout_sec=0.01)
            if got and i >= 20:  # the first ones warm up
                rtt.append((got[0] - t0) * 1e3)
        node.destroy_node()
        rclpy.shutdown()
    finally:
        pong.terminate()
        pong.wait(10)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    row = {"round_trip_p50_ms": pct(rtt, 50), "round_trip_p99_ms": pct(rtt, 99), "samples": len(rtt)}
    print("\n== floor: PoseStamped round trip between two rclpy processes ==")
    print(f"  p50 {row['round_trip_p50_ms']:.3f} ms, p99 {row['round_trip_p99_ms']:.3f} ms ({len(rtt)} samples)")
    return row


# What the floor's processes share: argv (role: -1 a recorder, else its index; n; how many
# frames or rounds; the executor), a node on that executor, and body(r), a 160-byte raw String
# message carrying the process's index and r.
PEER_PRELUDE = r"""
import struct, sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
me, n, count, executor = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
rclpy.init()
node = Node(f"bench_{me}" if me >= 0 else "recorder")
if executor == "lean":
    from herding_ros.lean_executor import LeanExecutor
    ex = LeanExecutor()
else:
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor()
ex.add_node(node)
def body(r):
    s = struct.pack("<ii", me, r) + b"x" * 143
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(s) + 1) + s + b"\x00"
def leave(status=0):
    # out without DDS's teardown: participants that all leave at once can deadlock in Fast DDS
    # 2.14's (see run_node); a bare peer has nothing more to write than what it printed
    import os
    if not isinstance(status, int):
        print(status, file=sys.stderr)
    sys.stdout.flush(); sys.stderr.flush()
    os._exit(status if isinstance(status, int) else 1)
def linger(seconds=1.0):
    # stay a while before leaving: a reader that lost one of this process's last messages gets
    # it again only from a writer that is still there (one peer that left at once hung another)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
def timed(publish, complete, patience=30.0):
    # after a second: publish r, spin until complete(r), count times; print ms per r after 20
    time.sleep(1.0)
    for r in range(count):
        if r == 20:
            t0 = time.perf_counter()
        publish(r)
        waited = time.monotonic()
        while not complete(r):
            ex.spin_once(timeout_sec=1.0)
            if time.monotonic() - waited > patience:
                leave(f"process {me}: round {r} not complete after {patience:g} s")
    print(f"{(time.perf_counter() - t0) / (count - 20) * 1e3:.4f}", flush=True)
    linger()
    leave(0)
"""


# One peer of an all-to-all round, the floor of approach 2's rounds: publish round r (a
# 160-byte message, raw, on one topic shared by all, like /herding/dual), wait until round r
# of every other peer is in, repeat; print the mean ms a round after 20 warm-up rounds. argv:
# peer index (-1: a recorder that only reads, like the monitor), peers, rounds, executor, and
# the topic's QoS as dual.reliability names it (reliable, the default, or best_effort).
ROUND_PEER = (
    PEER_PRELUDE
    + r"""
rounds = count
if len(sys.argv) > 5 and sys.argv[5] == "best_effort":  # as herding_ros.qos.DUAL_QOS_BEST_EFFORT
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
else:  # as herding_ros.qos.DUAL_QOS
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(String, "/bench/round", qos)
have = {}
def on(raw):
    peer, r = struct.unpack_from("<ii", raw, 8)
    if peer != me:
        have.setdefault(r, set()).add(peer)
node.create_subscription(String, "/bench/round", on, qos, raw=True)
deadline = time.monotonic() + 30
while pub.get_subscription_count() < n + 1 or node.count_publishers("/bench/round") < n + (me < 0):
    ex.spin_once(timeout_sec=0.05)
    if time.monotonic() > deadline:
        leave("the peers did not come up")
if me < 0:
    while len(have.get(rounds - 1, ())) < n and time.monotonic() < deadline + 120:
        ex.spin_once(timeout_sec=0.1)
    linger()
    leave(0 if len(have.get(rounds - 1, ())) >= n else "the recorder did not hear the last round")
timed(lambda r: pub.publish(body(r)), lambda r: len(have.get(r, ())) >= n - 1)
"""
)


# One process of a lockstep frame's floor: a hub (0, the simulator) publishes frame r on
# /bench/frame; each of n answerers (1..n, the dogs) answers it on /bench/answer; the hub sends
# frame r + 1 once all n answers are in; a recorder (-1, the monitor) reads both topics. The
# hub prints the mean ms a frame after 20 warm-up frames. argv: role, n, frames, executor.
FANOUT_PEER = (
    PEER_PRELUDE
    + r"""
frames = count
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
answers, last = {}, []
def on_answer(raw):
    peer, r = struct.unpack_from("<ii", raw, 8)
    answers.setdefault(r, set()).add(peer)
if me == 0:
    pub = node.create_publisher(String, "/bench/frame", qos)
    sub = node.create_subscription(String, "/bench/answer", on_answer, qos, raw=True)
    ready = lambda: pub.get_subscription_count() >= n + 1 and sub.get_publisher_count() >= n  # matched
elif me > 0:
    pub = node.create_publisher(String, "/bench/answer", qos)
    def on_frame(raw):
        r = struct.unpack_from("<ii", raw, 8)[1]
        pub.publish(body(r))
        last.append(r)
        answers.setdefault(r, set()).update(range(1, n + 1))  # this process is done at the last frame
    node.create_subscription(String, "/bench/frame", on_frame, qos, raw=True)
    ready = lambda: True
else:
    node.create_subscription(String, "/bench/answer", on_answer, qos, raw=True)
    on_frame = lambda raw: last.append(struct.unpack_from("<ii", raw, 8)[1])
    node.create_subscription(String, "/bench/frame", on_frame, qos, raw=True)
    ready = lambda: True
deadline = time.monotonic() + 30
while not ready():
    ex.spin_once(timeout_sec=0.05)
    if time.monotonic() > deadline:
        leave("the processes did not come up")
if me != 0:
    done = lambda: last and last[-1] == frames - 1 and len(answers.get(frames - 1, ())) == n
    while not done() and time.monotonic() < deadline + 120:
        ex.spin_once(timeout_sec=0.1)
    linger()
    leave(0 if done() else "the last frame never came")
timed(lambda r: pub.publish(body(r)), lambda r: len(answers.get(r, ())) >= n)
"""
)


def bench_fanout_floor(n: int, executor: str = "lean", frames: int = 1000) -> float:
    """ms a lockstep frame of bare processes (FANOUT_PEER): a hub sends a frame, n answer it, a
    recorder reads both; the floor of a lockstep frame through n dog processes, no herding in it."""
    import subprocess

    env = dict(os.environ, ROS_DOMAIN_ID=str(90 + os.getpid() % 10), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    argv = [sys.executable, "-c", FANOUT_PEER]
    procs = [
        subprocess.Popen([*argv, str(i), str(n), str(frames), executor], env=env, stdout=subprocess.PIPE, text=True)
        for i in range(-1, n + 1)
    ]
    try:
        hub = procs[1].communicate(timeout=180)[0]
        for p in procs:
            p.wait(30)
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    if procs[1].returncode:
        raise RuntimeError(f"the hub of the frame floor failed (exit codes {[p.returncode for p in procs]})")
    return float(hub)


def bench_round_floor(n: int, executor: str = "lean", rounds: int = 600, reliability: str = "reliable") -> float:
    """ms a round of ``n`` bare peer processes and a recorder, all to all (ROUND_PEER), on a topic
    of ``reliability`` (dual.reliability's names): the floor of approach 2's rounds on a complete
    graph, with no herding in them."""
    import subprocess

    env = dict(os.environ, ROS_DOMAIN_ID=str(90 + os.getpid() % 10), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    argv = [sys.executable, "-c", ROUND_PEER]
    procs = [
        subprocess.Popen(
            [*argv, str(i), str(n), str(rounds), executor, reliability], env=env, stdout=subprocess.PIPE, text=True
        )
        for i in range(-1, n)
    ]
    try:
        outs = [p.communicate(timeout=180)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    if any(p.returncode for p in procs):
        raise RuntimeError(f"a round peer failed (exit codes {[p.returncode for p in procs]})")
    return float(np.mean([float(o) for o in outs[1:]]))


def graph_run(data: dict, inspect=None, **kw) -> tuple[int, dict, list[float]]:
    """The scenario ``data`` through the whole graph (a domain of the launcher's choosing):
    exit status, summary, and the frame-to-last-setpoint latencies (ms) from its bag.
    ``inspect(out_dir)`` reads the run's outputs before they are deleted (its answer goes into
    the summary as ``inspected``)."""
    from herding_core.scenario import parse_scenario
    from herding_sim.launcher import run_graph

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scenario.yaml"
        path.write_text(yaml.safe_dump(data))
        os.environ.pop("ROS_DOMAIN_ID", None)
        code, summary = run_graph(parse_scenario(data, str(path)), path, Path(tmp) / "out", **kw)
        if summary.get("ended") == "interrupted":  # the launcher took the Ctrl-C to stop its graph: stop here too
            raise KeyboardInterrupt
        bag = Path(tmp) / "out" / "run.mcap"
        frames = bag_frames(bag)[0] if bag.exists() else []
        lat = [(last - first) / 1e6 for _, first, last in frames]
        summary["steady_fps"], summary["first_frame_ms"] = steady_rate(frames)
        if inspect is not None:
            summary["inspected"] = inspect(Path(tmp) / "out")
    return code, summary, lat


def floor_table(into: dict, key: str, what: str, measure, sizes, rclpy_count: int, per_second: bool = False) -> dict:
    """A floor (``measure(n)``, ms) at each size with LeanExecutor and with rclpy's executor
    (``rclpy_count`` frames or rounds), printed and kept in ``into[key]`` and
    ``into[key + "_rclpy_executor"]``; returns the LeanExecutor figures by size."""
    lean = {n: measure(n) for n in sizes}
    slow = {n: measure(n, "rclpy", rclpy_count) for n in sizes}
    into[key] = {str(n): ms for n, ms in lean.items()}
    into[key + "_rclpy_executor"] = {str(n): ms for n, ms in slow.items()}
    print(f"\n== floor: {what}, ms ==")
    for n in sizes:
        rate = f" ({1e3 / lean[n]:.0f} a second)" if per_second else ""
        print(f"  n = {n}: {lean[n]:.3f}{rate} with LeanExecutor, {slow[n]:.3f} with rclpy's SingleThreadedExecutor")
    return lean


def bench_graph(sizes, controllers, duration: float) -> dict:
    from herding_core.engine import simulate
    from herding_core.scenario import MAX_COORDINATE, parse_scenario

    out: dict = {"floor": bench_floor()}
    rtt = out["floor"]["round_trip_p50_ms"]
    # a lockstep frame's floor: a hub, n answerers and a recorder, bare (FANOUT_PEER)
    frame_floor = floor_table(
        out["floor"],
        "lockstep_frame_ms",
        "a lockstep frame of bare rclpy processes (a hub sends, n answer, a recorder reads)",
        bench_fanout_floor,
        sizes,
        500,
        per_second=True,
    )
    # approach 2's floor: a round of n bare processes and a recorder, all to all (ROUND_PEER)
    rounds_floor = (
        floor_table(
            out["floor"],
            "dual_round_ms",
            "an all-to-all round of n bare rclpy processes and a recorder",
            bench_round_floor,
            sizes,
            300,
        )
        if "dual_subgradient" in controllers
        else {}
    )
    print("\n== ROS 2 graph, lockstep: frames per second, frame-to-last-setpoint latency, memory ==")
    print(f"   (beside: the in-process engine on the same scenario, and the latency over the {rtt:.2f} ms round trip)")
    print(
        f"{'n=m':>5} {'controller':>17} {'mode':>8} {'fps':>7} {'steady':>7} {'x floor':>7} {'frame 0 ms':>10} "
        f"{'in-proc fps':>11} "
        f"{'wall ratio':>10} {'lat p50 ms':>11} {'/ rtt':>6} {'lat p99 ms':>11} {'rounds':>7} {'ms/round':>9} "
        f"{'/ floor':>7} "
        f"{'dog MB':>7} {'total MB':>8} {'procs':>6} {'faults':>6} {'start s':>7}"
    )
    print("   (fps: all frames over the run's wall time; steady: once frame 0 is answered, the latency p99 too;")
    print("    x floor: a steady frame's time over the bare lockstep frame's; ms/round: the slope of a dog's step")
    print("    time against its rounds (round_cost); / floor: that over a bare round's; start s: the launch to")
    print("    frame 0, summary.json's start_up_s)")
    for n in sizes:
        for c, mode in [(c, m) for c in controllers for m in ("faithful", "robust")]:
            data = nvn_scenario(n, c, duration)
            if mode == "robust":
                make_robust(data)
            ref = simulate(parse_scenario(data))
            dual = distributed(c)
            code, summary, lat = graph_run(
                data, timeout=600, inspect=(lambda out: round_cost(out / "run.mcap")) if dual else None
            )
            statuses = summary.get("iterations_median", 0.0)
            frames = summary.get("frames", 0)
            wall = summary.get("wall_time") or float("nan")
            dog_mb = [v for k, v in summary.get("peak_rss_mb", {}).items() if k.endswith("_controller")]
            sim = summary.get("simulator", {})
            row = {
                "ok": code == 0,
                "mode": mode,
                "frames": frames,
                "fps": frames / wall if wall else float("nan"),
                # frames/s once frame 0 is answered: frame 0 waits for every dog's first step and
                # for DDS to report every other dog alive (up to one liveliness announcement, 1.3 s)
                "steady_fps": summary.get("steady_fps"),
                "floor_fps": 1e3 / frame_floor[n],
                "first_frame_ms": summary.get("first_frame_ms"),
                "in_process_fps": len(ref.t) / ref.wall_time,
                "wall_ratio_graph_to_in_process": wall / ref.wall_time,
                "steady_wall_ratio": (len(ref.t) / ref.wall_time) / summary["steady_fps"]
                if summary.get("steady_fps")
                else None,
                "total_peak_rss_mb": sum(summary.get("peak_rss_mb", {}).values()),
                "fault_events": len(summary.get("fault_events", [])),
                "missing_commands": sim.get("missing_commands"),
                "latency_p50_ms": pct(lat, 50),
                "latency_p99_ms": pct(lat, 99),
                "steady_latency_p99_ms": pct(lat[1:], 99),
                "dual_rounds_median": statuses if distributed(c) else None,
                "dual_ms_per_round": (
                    summary.get("solve_time_median_us", 0) / 1e3 / statuses if distributed(c) and statuses else None
                ),
                "dual_round_floor_ms": rounds_floor.get(n) if distributed(c) else None,
                # a round's cost by a line through (rounds, step time) of every status: round_cost
                "dual_round_fit": summary.get("inspected") if dual else None,
                "dog_peak_rss_mb": max(dog_mb) if dog_mb else None,
                "processes": len(summary.get("processes", {})),
                **cpu_fields(summary),
                "breached": summary.get("breached"),
                "start_up_s": summary.get("start_up_s"),  # the launch to frame 0
                # the in-process run left the arena (the faithful approach 1 can run away): the
                # graph drops those poses as garbage and its dogs wait pose_wait for each frame
                "runaway": bool(np.abs(np.asarray(ref.x_D)).max() > MAX_COORDINATE),
            }
            out[f"{n}v{n}/{c}" + ("/robust" if mode == "robust" else "")] = row
            rounds = f"{row['dual_rounds_median']:.0f}" if row["dual_rounds_median"] else "-"
            fit = row["dual_round_fit"] or {}
            per = f"{fit['round_ms']:.2f}" if fit else "-"
            floor = f"{fit['round_ms'] / row['dual_round_floor_ms']:.1f}" if fit and row["dual_round_floor_ms"] else "-"
            print(
                f"{n:>5} {c:>17} {mode:>8} {row['fps']:>7.1f} {row['steady_fps'] or np.nan:>7.1f} "
                f"{row['floor_fps'] / (row['steady_fps'] or np.nan):>7.1f} "
                f"{row['first_frame_ms'] or np.nan:>10.0f} {row['in_process_fps']:>11.0f} "
                f"{row['wall_ratio_graph_to_in_process']:>10.1f} {row['latency_p50_ms']:>11.2f} "
                f"{row['latency_p50_ms'] / rtt:>6.1f} {row['steady_latency_p99_ms']:>11.2f} {rounds:>7} {per:>9} "
                f"{floor:>7} "
                f"{row['dog_peak_rss_mb'] or 0:>7.0f} {row['total_peak_rss_mb']:>8.0f} {row['processes']:>6} "
                f"{row['fault_events'] + (row['missing_commands'] or 0):>6} {row['start_up_s'] or np.nan:>7.1f}"
                + ("" if row["ok"] else "  (did not complete)")
                + ("  (runaway: dogs beyond the arena, poses dropped)" if row["runaway"] else "")
            )
    return out


def bench_realtime(sizes, controllers, duration: float) -> dict:
    """20 Hz of wall time, robust mode (dogs 0.8, sheep 0.2 m/s): commands that missed their frame,
    frame-to-setpoint latency, and each dog's step time (p99), against the round-trip floor."""

    out = {}
    print(f"\n== ROS 2 graph, realtime 20 Hz for {duration:g} s, robust mode ==")
    print(
        f"{'n=m':>5} {'controller':>17} {'missed':>7} {'faults':>7} {'lat p50 ms':>11} {'lat p99 ms':>11} "
        f"{'step p99 ms':>12} {'loop p50 ms':>12} {'loop p99 ms':>12}"
    )
    print("   (lat: frame to last setpoint, as the recorder received them; loop: frame sent to each dog's")
    print("    answer received, at the simulator: simulator.answer_latency_ms)")
    for n in sizes:
        for c in controllers:
            data = nvn_scenario(n, c, duration)
            make_robust(data)
            code, summary, lat = graph_run(data, clock="realtime", timeout=duration + 300)
            row = {
                "completed": code == 0,
                "missed_commands": summary.get("simulator", {}).get("missing_commands"),
                "fault_events": len(summary.get("fault_events", [])),
                "latency_p50_ms": pct(lat, 50),
                "latency_p99_ms": pct(lat, 99),
                "step_p99_ms": (summary.get("solve_time_p99_us") or float("nan")) / 1e3,
                "loop_latency_ms": summary.get("simulator", {}).get("answer_latency_ms"),
                **cpu_fields(summary),
            }
            loop = row["loop_latency_ms"] or {}
            out[f"{n}v{n}/{c}/robust/realtime"] = row
            print(
                f"{n:>5} {c:>17} {row['missed_commands']!s:>7} {row['fault_events']:>7} {row['latency_p50_ms']:>11.2f} "
                f"{row['latency_p99_ms']:>11.2f} {row['step_p99_ms']:>12.1f} {loop.get('p50') or np.nan:>12.2f} "
                f"{loop.get('p99') or np.nan:>12.2f}"
            )
    return out


def bench_predict(duration: float = 15.0) -> dict:
    """The predictive guard (robust.predict) through the graph, realtime 20 Hz: each dog's whole step
    (rows, its plan, the QP: DogStatus.solve_time) at p50 / p99, missed commands, beside the same
    step in-process and the round-trip floor. 3 v 3 one_to_one (sheep 0.4 m/s), 2 v 4 centralized
    and dual_subgradient (sheep 0.2 m/s): issue 14's configurations, seed 1 of herd sweep."""
    from herding_core.engine import simulate
    from herding_core.herding import HerdingController
    from herding_core.scenario import parse_scenario
    from herding_core.starts import Ranges, random_scenario

    out: dict = {"floor": bench_floor()}
    rtt = out["floor"]["round_trip_p50_ms"]
    print(f"\n== Predictive guard through the graph, realtime 20 Hz for {duration:g} s ==")
    print(f"   (beside: the same dog step in-process, and the {rtt:.2f} ms round trip)")
    print(
        f"{'config':>24} {'step p50 ms':>12} {'step p99 ms':>12} {'in-proc p50':>12} {'in-proc p99':>12} "
        f"{'/ rtt':>6} {'missed':>7} {'faults':>7}"
    )
    configs = (("one_to_one", 3, 3, 0.4), ("centralized", 2, 4, 0.2), ("dual_subgradient", 2, 4, 0.2))
    for controller, n, m, v_S in configs:
        r = Ranges(
            n_dogs=n,
            n_sheep=m,
            max_speed=0.8,
            sheep_max_speed=v_S,
            mode="robust",
            duration=duration,
            robust=(("predict", True),),
        )
        data = random_scenario(r, controller, 1)
        s = parse_scenario(data)
        run = simulate(s)
        ctrl = HerdingController(s, run.x_S[0], run.x_D[0])
        local = []
        for x_S, x_D in zip(run.x_S[:-1], run.x_D[:-1], strict=True):
            t0 = time.perf_counter()
            ctrl.command(ctrl.problem(x_S, x_D, np.zeros((n, 2)), [0]), [0])
            local.append(1e3 * (time.perf_counter() - t0))
        code, summary, _ = graph_run(data, clock="realtime", timeout=duration + 300)
        row = {
            "completed": code == 0,
            "step_p50_ms": (summary.get("solve_time_median_us") or float("nan")) / 1e3,
            "step_p99_ms": (summary.get("solve_time_p99_us") or float("nan")) / 1e3,
            "in_process_step_p50_ms": pct(local, 50),
            "in_process_step_p99_ms": pct(local, 99),
            "missed_commands": summary.get("simulator", {}).get("missing_commands"),
            "fault_events": len(summary.get("fault_events", [])),
            "breached": summary.get("breached"),
        }
        key = f"{n}v{m}/{controller}/predict/realtime"
        out[key] = row
        print(
            f"{key:>24} {row['step_p50_ms']:>12.1f} {row['step_p99_ms']:>12.1f} {row['in_process_step_p50_ms']:>12.1f} "
            f"{row['in_process_step_p99_ms']:>12.1f} {row['step_p99_ms'] / rtt:>6.0f} {row['missed_commands']!s:>7} "
            f"{row['fault_events']:>7}" + ("" if row["completed"] else "  (did not complete)")
        )
    return out


# --------------------------------------------------------------------------------------
# Approach 2 on sparse graphs (issue 12)
# --------------------------------------------------------------------------------------


def ring_edges(kind: str, n: int) -> np.ndarray:
    from herding_core.graph import complete_graph
    from herding_core.scenario import named_edges

    names = [f"dog_{k}" for k in range(n)]
    edges = named_edges(kind, names)
    if edges is None:
        return complete_graph(n)
    adj = np.zeros((n, n), dtype=bool)
    for a, b in edges:
        adj[names.index(a), names.index(b)] = adj[names.index(b), names.index(a)] = True
    return adj


def closed_loop_states(n: int):
    """States of an n v n closed-loop run where eq. (12) is feasible and its answer is not
    zero: [(rows, u*, the rows of the state before)]."""
    from herding_core.engine import simulate
    from herding_core.herding import HerdingController
    from herding_core.qp import QPForm, QPStatus, SlackQP
    from herding_core.scenario import parse_scenario

    s = parse_scenario(nvn_scenario(n, "centralized", 5.0))
    run = simulate(s)
    ctrl = HerdingController(s)
    out = []
    for k in range(1, len(run.u_cmd)):
        rows = ctrl.rows(run.x_S[k], run.x_D[k])
        rn = rows.normalized()
        ans = SlackQP(QPForm()).solve(rn.A_C, rn.b)
        if ans.status == QPStatus.SOLVED and np.linalg.norm(ans.u) > 0.05:
            out.append((rows, ans.u, ctrl.rows(run.x_S[k - 1], run.x_D[k - 1])))
    return out


def bench_sparse_rounds(sizes=(5, 10, 20), kinds=("ring", "path"), cap: int = 5000) -> dict:
    """Rounds until every dog's command is within 1e-3 (relative) of eq. (12)'s, closed-loop
    states, warm (the previous step's state) and cold: the relay against the paper's rule."""
    from herding_core.dual_subgradient import DualAgent, RelayAgent, run_in_memory, solve_dual
    from herding_core.graph import metropolis_weights
    from herding_core.scenario import DualSettings

    out = {}
    print("\n== approach 2 on sparse graphs: rounds to 1e-3 (relative) of eq. (12), closed-loop states ==")
    print("   (relay: dogs relay their blocks of eq. (12) and solve it; diminishing: the paper's rule,")
    print(f"    Algorithm 1 with Metropolis weights, capped at {cap} rounds;")
    print("    goal: warm median <= 30, p95 <= 100, cold <= 300)")
    head = f"{'n':>4} {'graph':>6} {'method':>12} {'states':>7} {'warm med':>9} {'warm p95':>9} {'cold med':>9}"
    print(f"{head} {'max err':>9}")
    for n in sizes:
        states = closed_loop_states(n)
        picks = states[:: max(1, len(states) // 8)][:8]
        for kind in kinds:
            W = metropolis_weights(ring_edges(kind, n))
            # relay: one agent per dog, messages in memory, every state in order (warm)
            agents = [RelayAgent([k], n, DualSettings(step="relay")) for k in range(n)]
            warm, errs = [], []
            for key, (rows, ref, _) in enumerate(states):
                run_in_memory(agents, key, rows.normalized(), W, n)
                u = np.concatenate([a.result.u for a in agents])
                errs.append(np.linalg.norm(u - ref) / max(np.linalg.norm(ref), 1e-9))
                warm.append(max(a.result.rounds for a in agents))
            cold = []
            for rows, _, _ in picks:
                fresh = [RelayAgent([k], n, DualSettings(step="relay")) for k in range(n)]
                run_in_memory(fresh, 0, rows.normalized(), W, n)
                cold.append(max(a.result.rounds for a in fresh))
            row = {
                "states": len(states),
                "warm_median": pct(warm, 50),
                "warm_p95": pct(warm, 95),
                "cold_median": pct(cold, 50),
                "max_rel_err": float(max(errs)),
            }
            out[f"{kind}{n}/relay"] = row
            print(
                f"{n:>4} {kind:>6} {'relay':>12} {len(states):>7} {row['warm_median']:>9.0f} {row['warm_p95']:>9.0f} "
                f"{row['cold_median']:>9.0f} {row['max_rel_err']:>9.1e}"
            )
            # the paper's rule, on the picked states: cold, and warm from the state before
            w, c = [], []
            for rows, ref, prev in picks:
                c.append(rounds_to(rows, W, "diminishing", ref, None, cap)[1e-3])
                d = DualAgent(range(n), n, DualSettings(K_max=cap, tol=0.0, step="diminishing"))
                solve_dual(prev.normalized(), W, d.settings, agent=d)
                w.append(rounds_to(rows, W, "diminishing", ref, d.warm, cap)[1e-3])
            row = {"states": len(picks), "warm_median": pct(w, 50), "warm_p95": pct(w, 95), "cold_median": pct(c, 50)}
            row["cap"] = cap
            out[f"{kind}{n}/diminishing"] = row
            print(
                f"{n:>4} {kind:>6} {'diminishing':>12} {len(picks):>7} {fmt_rounds(row['warm_median'], cap):>9} "
                f"{fmt_rounds(row['warm_p95'], cap):>9} {fmt_rounds(row['cold_median'], cap):>9} {'-':>9}"
            )
    return out


def bench_sparse_loss(loss: float = 0.3, n: int = 5) -> dict:
    """Commands more than 0.1 m/s off eq. (12)'s when each multiplier message is lost with
    probability ``loss`` (in memory, one agent per dog, closed-loop states in order)."""
    from herding_core.dual_subgradient import make_agent, run_in_memory
    from herding_core.graph import metropolis_weights
    from herding_core.scenario import DualSettings

    out = {}
    states = closed_loop_states(n)
    print(f"\n== approach 2 under {loss:.0%} message loss, {n} dogs: commands > 0.1 m/s off eq. (12) (goal <= 1 %) ==")
    print(f"{'graph':>9} {'method':>12} {'commands':>9} {'> 0.1 off':>10} {'median off':>11} {'missed/step':>12}")
    for kind, step in (("ring", "relay"), ("complete", "accelerated"), ("ring", "diminishing")):
        W = metropolis_weights(ring_edges(kind, n))
        settings = DualSettings(step=step, tol=1e-5, K_max=2000)
        agents = [make_agent([k], n, settings) for k in range(n)]
        rng = np.random.default_rng(5)
        off, missed = [], []
        for key, (rows, ref, _) in enumerate(states):
            run_in_memory(agents, key, rows.normalized(), W, n, lost=lambda m, j, rng=rng: rng.random() < loss)
            u = np.concatenate([a.result.u for a in agents])
            off += list(np.hypot(*(u - ref).T))
            missed.append(sum(a.result.missed for a in agents))
        row = {
            "commands": len(off),
            "share_off_0.1": float(np.mean(np.array(off) > 0.1)),
            "median_off": pct(off, 50),
            "missed_per_step": pct(missed, 50),
        }
        out[f"{kind}{n}/{step}/loss{loss:g}"] = row
        print(
            f"{kind:>9} {step:>12} {row['commands']:>9} {row['share_off_0.1']:>10.1%} {row['median_off']:>11.1e} "
            f"{row['missed_per_step']:>12.0f}"
        )
    return out


def bench_sparse_radius(sizes=(5, 10), radii=(0.3, 0.6, 1.0)) -> dict:
    """Range-limited graphs (dual.comm_radius, every frame): how often the graph splits, and
    on the steps where it is connected, the relay's commands against eq. (12)'s."""
    from herding_core.engine import simulate
    from herding_core.herding import HerdingController
    from herding_core.scenario import parse_scenario

    out = {}
    print("\n== range-limited graph (dual.comm_radius), relay, robust 0.8 / 0.2 m/s, in-process ==")
    print(f"{'n=m':>5} {'radius m':>9} {'steps':>6} {'split':>6} {'max pieces':>11} {'connected: max |u - eq.12|':>27}")
    for n in sizes:
        for radius in radii:
            data = nvn_scenario(n, "dual_subgradient", 5.0)
            make_robust(data, dual={"comm_radius": radius})
            s = parse_scenario(data)
            run = simulate(s)
            summ = run.summary()
            central = HerdingController(s.with_(controller="centralized"))
            relay = HerdingController(s)
            worst = 0.0
            for k in range(len(run.u_cmd)):
                cmds, _ = relay.step(run.x_S[k], run.x_D[k], np.zeros((n, 2)))
                if cmds[0].graph_pieces != 1:
                    continue
                ref, _ = central.step(run.x_S[k], run.x_D[k], np.zeros((n, 2)))
                worst = max(worst, float(np.max(np.abs([c.u_sent - r.u_sent for c, r in zip(cmds, ref, strict=True)]))))
            row = {
                "steps": summ["steps"],
                "split_steps": summ["graph_split_steps"],
                "pieces_max": summ["graph_pieces_max"],
                "connected_max_abs_diff": worst,
            }
            out[f"{n}v{n}/radius{radius:g}"] = row
            print(
                f"{n:>5} {radius:>9g} {row['steps']:>6} {row['split_steps']:>6} {row['pieces_max']:>11} "
                f"{row['connected_max_abs_diff']:>27.1e}"
            )
    return out


def setpoint_error(s, out_dir: Path) -> dict:
    """Each recorded setpoint against eq. (12) solved on the frame it answers (robust,
    centralized, the same core): median and p95 of the largest per-dog difference, m/s."""
    import csv

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from herding_core.herding import HerdingController

    names = [b.name for b in s.sheep + s.dogs]
    frames: dict[int, np.ndarray] = {}
    with (out_dir / "trajectory.csv").open() as fh:
        for r in csv.DictReader(fh):
            key = round(float(r["t"]) / s.dt)
            frames.setdefault(key, np.full((len(names), 2), np.nan))[names.index(r["body"])] = (
                float(r["x"]),
                float(r["y"]),
            )
    sent: dict[int, dict[str, np.ndarray]] = {}
    with (out_dir / "run.mcap").open("rb") as fh:
        for _s, ch, _m, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if ch.topic.endswith("/velocity_setpoint"):
                key = round((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9) / s.dt)
                sent.setdefault(key, {})[ch.topic.split("/")[1]] = np.array([msg.twist.linear.x, msg.twist.linear.y])
    central = HerdingController(s.with_(controller="centralized"))
    m = len(s.sheep)
    diffs = []
    for key in sorted(sent):
        x = frames.get(key)
        if x is None or np.isnan(x).any():
            continue
        ref, _ = central.step(x[:m], x[m:], np.zeros((len(s.dogs), 2)))
        diffs.append(
            max(
                float(np.hypot(*(u - ref[s.dogs.index(next(d for d in s.dogs if d.name == name))].u_sent)))
                for name, u in sent[key].items()
            )
        )
    return {"frames_compared": len(diffs), "median_m_s": pct(diffs, 50), "p95_m_s": pct(diffs, 95)}


def bench_sparse_netns(duration: float = 60.0, drops=(0.02, 0.1), netem: str | None = "delay 5ms 2ms loss 2%") -> dict:
    """5 dogs on a ring (the relay), each on a network namespace of its own (DDS over UDP),
    20 Hz realtime: completed, late commands, latency, step time, and the setpoints against
    eq. (12) on the frames they answer. tc netem where the kernel has it; message loss by the
    dogs' fault injection (--drop) in any case."""
    from herding_core.scenario import parse_scenario
    from herding_sim.faults import parse_faults
    from herding_sim.netns import LabNetwork, NetnsError

    out: dict = {}
    print(f"\n== 5 dogs on a ring, each on its own network namespace, realtime 20 Hz, {duration:g} s, relay ==")
    try:
        with LabNetwork(["probe"], netem):
            pass
        shaping = netem
    except NetnsError as e:
        print(f"   tc netem: {e}; the links run unshaped")
        shaping = None
    out["netem"] = shaping
    out["duration"] = duration
    print(
        f"{'drop':>5} {'done':>5} {'late cmds':>9} {'lat p50 ms':>11} {'lat p99 ms':>11} {'step p99 ms':>12} "
        f"{'|u - eq.12| med':>16} {'p95':>8} {'exact':>6}"
    )
    for drop in drops:
        data = nvn_scenario(5, "dual_subgradient", duration)
        # round_timeout as in the arena's parameters (herding_sim/config/arena.params.yaml)
        dual = {"graph": "ring", "round_timeout": 0.02}
        make_robust(data, dual=dual)
        s = parse_scenario(data)
        faults = parse_faults(s, [], [f"/herding/dual:{drop}"], [], [], [])
        code, summary, lat = graph_run(
            data,
            inspect=lambda d, s=s: setpoint_error(s, d),
            clock="realtime",
            timeout=duration + 300,
            netns=True,
            netem=shaping,
            faults=faults,
        )
        err = summary.get("inspected", {})
        counts = summary.get("qp_status_counts", {})
        row = {
            "completed": code == 0,
            "late_commands": summary.get("simulator", {}).get("missing_commands"),
            "latency_p50_ms": pct(lat, 50),
            "latency_p99_ms": pct(lat, 99),
            "step_p99_ms": (summary.get("solve_time_p99_us") or float("nan")) / 1e3,
            "setpoint_vs_eq12": err,
            "exact_share": counts.get("solved", 0) / max(1, sum(counts.values())),
            "link_bytes": summary.get("network", {}).get("links"),
        }
        out[f"ring5/relay/netns/drop{drop:g}"] = row
        print(
            f"{drop:>5.0%} {row['completed']!s:>5} {row['late_commands']!s:>9} {row['latency_p50_ms']:>11.1f} "
            f"{row['latency_p99_ms']:>11.1f} {row['step_p99_ms']:>12.1f} {err.get('median_m_s', float('nan')):>16.1e} "
            f"{err.get('p95_m_s', float('nan')):>8.1e} {row['exact_share']:>6.0%}"
        )
    return out


LIVE_CLIENT = r"""
import asyncio, json, sys, time
import websockets
async def main(port):
    while True:
        try:
            ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
            break
        except OSError:
            await asyncio.sleep(0.1)
    n = 0
    async with ws:
        async for m in ws:
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in d["channels"]]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                n += 1
asyncio.run(main(int(sys.argv[1])))
"""


def bench_live(n: int = 5, duration: float = 5.0, repeats: int = 3) -> dict:
    """What the live view costs a run: the same lockstep graph without it, and with it serving
    a Foxglove client subscribed to every channel (the client is a process of its own), the two
    alternated ``repeats`` times (a lockstep run's speed varies by some 10 % from run to run)."""
    import socket
    import subprocess

    out = {}
    print(f"\n== live view (Foxglove WebSocket): {n} v {n} one_to_one robust, lockstep, {duration:g} s ==")
    print(f"{'live':>6} {'fps':>7} {'monitor MB':>11} {'ratio':>6}")
    fps_of: dict[bool, list[float]] = {False: [], True: []}
    rss_of: dict[bool, list[float]] = {False: [], True: []}
    for live in (False, True) * repeats:
        data = nvn_scenario(n, "one_to_one", duration)
        make_robust(data)
        extra, client = None, None
        if live:
            with socket.socket() as sk:
                sk.bind(("127.0.0.1", 0))
                port = sk.getsockname()[1]
            extra = {"monitor": {"live_port": port}}
            client = subprocess.Popen([sys.executable, "-c", LIVE_CLIENT, str(port)], start_new_session=True)
        try:
            code, summary, _ = graph_run(data, timeout=600, extra_params=extra)
        finally:
            if client is not None:
                client.terminate()
                client.wait(10)
        wall = summary.get("wall_time") or float("nan")
        fps_of[live].append(summary.get("frames", 0) / wall if code == 0 else float("nan"))
        rss_of[live].append(summary.get("peak_rss_mb", {}).get("monitor") or float("nan"))
    base = pct(fps_of[False], 50)
    for live in (False, True):
        row = {
            "fps_median": pct(fps_of[live], 50),
            "fps_runs": fps_of[live],
            "monitor_peak_rss_mb": pct(rss_of[live], 50),
            "fps_ratio_to_without": pct(fps_of[live], 50) / base,
        }
        out[f"{n}v{n}/one_to_one/robust/live={live}"] = row
        fps, mb, ratio = row["fps_median"], row["monitor_peak_rss_mb"], row["fps_ratio_to_without"]
        print(f"{live!s:>6} {fps:>7.1f} {mb:>11.0f} {ratio:>6.2f}")
    return out


def bench_scale(sizes, compose: int, duration: float) -> dict:
    """Past 10 dogs: K dogs (and their bridges) per process (herd run --compose K), one_to_one,
    robust mode (dogs 0.8, sheep 0.2 m/s; the faithful approach 1 runs away at this size, its dogs
    beyond the arena within 1 s), lockstep; frames per second against the in-process engine, and
    memory per process and in total."""
    from herding_core.engine import simulate
    from herding_core.scenario import parse_scenario

    out = {}
    print(f"\n== ROS 2 graph past 10 dogs: {compose} dogs per process, one_to_one, robust, lockstep ==")
    print(
        f"{'n=m':>5} {'done':>5} {'fps':>7} {'steady':>7} {'in-proc fps':>11} {'procs':>6} {'max MB/proc':>11} "
        f"{'total MB':>9}"
    )
    for n in sizes:
        data = nvn_scenario(n, "one_to_one", duration)
        make_robust(data)
        ref = simulate(parse_scenario(data))
        code, summary, _ = graph_run(data, timeout=1800, compose=compose)
        rss = summary.get("peak_rss_mb", {})
        wall = summary.get("wall_time") or float("nan")
        row = {
            "completed": code == 0,
            "frames": summary.get("frames", 0),
            "fps": summary.get("frames", 0) / wall if wall else float("nan"),
            "steady_fps": summary.get("steady_fps"),
            "in_process_fps": len(ref.t) / ref.wall_time,
            "processes": len(summary.get("processes", {})),
            "peak_rss_mb": rss,
            "total_peak_rss_mb": sum(rss.values()),
            "fault_events": len(summary.get("fault_events", [])),
            **cpu_fields(summary),
        }
        out[f"{n}v{n}/one_to_one/robust/compose{compose}"] = row
        print(
            f"{n:>5} {row['completed']!s:>5} {row['fps']:>7.1f} {row['steady_fps'] or np.nan:>7.1f} "
            f"{row['in_process_fps']:>11.0f} {row['processes']:>6} "
            f"{max(rss.values(), default=0):>11.0f} {row['total_peak_rss_mb']:>9.0f}"
        )
    return out


def bench_transport(sizes, controllers, duration: float) -> dict:
    """Issue 11's profile, as figures: the same lockstep run with rclpy's SingleThreadedExecutor
    or LeanExecutor in every node process, and the dogs reading a pose topic per body or one
    NamedPoseArray per frame. Per variant: frames/s, and the CPU (ms) each kind of process
    costs per frame (from /proc, while frames flowed), beside the in-process engine."""
    from herding_core.engine import simulate
    from herding_core.scenario import parse_scenario
    from herding_sim.launcher import process_kind

    out: dict = {"floor": bench_floor()}
    print("\n== where a lockstep frame's CPU goes: executor x pose transport ==")
    print(f"   (floor: a PoseStamped round trip {out['floor']['round_trip_p50_ms']:.2f} ms p50)")
    print(
        f"{'n=m':>4} {'controller':>17} {'executor':>8} {'poses':>8} {'fps':>6} {'in-proc':>7} {'ratio':>6} "
        f"{'CPU ms/frame: dog':>17} {'bridge':>6} {'sim':>6} {'monitor':>7} {'all':>6} {'faults':>6}"
    )
    variants = [("rclpy", "per_body"), ("rclpy", "frame"), ("lean", "per_body"), ("lean", "frame")]
    for n in sizes:
        for c in controllers:
            data = nvn_scenario(n, c, duration)
            make_robust(data)
            ref = simulate(parse_scenario(data))
            for executor, poses in variants:
                os.environ["HERDING_EXECUTOR"] = executor
                try:
                    code, summary, _ = graph_run(data, timeout=600, poses=poses)
                finally:
                    os.environ.pop("HERDING_EXECUTOR", None)
                cpu = summary.get("cpu_per_frame_ms") or {}

                def kind(which: str, cpu=cpu) -> float:  # the mean over the processes of a kind
                    v = [ms for name, ms in cpu.items() if process_kind(name) == which]
                    return float(np.mean(v)) if v else float("nan")

                frames, wall = summary.get("frames", 0), summary.get("wall_time") or float("nan")
                sim = summary.get("simulator", {})
                row = {
                    "ok": code == 0,
                    "fps": frames / wall,
                    "in_process_fps": len(ref.t) / ref.wall_time,
                    "wall_ratio_graph_to_in_process": wall / ref.wall_time,
                    "cpu_ms_per_frame": cpu,
                    "dog_cpu_ms": kind("dog"),
                    "bridge_cpu_ms": kind("bridge"),
                    "sim_cpu_ms": kind("simulator"),
                    "monitor_cpu_ms": kind("monitor"),
                    "total_cpu_ms": float(sum(cpu.values())) if cpu else float("nan"),
                    "faults": len(summary.get("fault_events", [])) + (sim.get("missing_commands") or 0),
                }
                out[f"{n}v{n}/{c}/{executor}/{poses}"] = row
                print(
                    f"{n:>4} {c:>17} {executor:>8} {poses:>8} {row['fps']:>6.1f} {row['in_process_fps']:>7.0f} "
                    f"{row['wall_ratio_graph_to_in_process']:>6.1f} {row['dog_cpu_ms']:>17.2f} "
                    f"{row['bridge_cpu_ms']:>6.2f} {row['sim_cpu_ms']:>6.2f} {row['monitor_cpu_ms']:>7.2f} "
                    f"{row['total_cpu_ms']:>6.1f} {row['faults']:>6}" + ("" if row["ok"] else "  (did not complete)")
                )
    return out


def bench_dual_qos(n: int = 5, duration: float = 5.0, repeats: int = 2) -> dict:
    """Approach 2's rounds reliable (the contract's default) against best effort
    (``dual.reliability``), n v n, lockstep, faithful, Algorithm 1 on the complete graph: steady
    frames/s and the CPU a frame of all the processes, beside the floor of each QoS measured in
    the same bench run (an all-to-all round of n bare processes and a recorder, ROUND_PEER). The
    runs alternate, ``repeats`` of each."""
    from herding_core.scenario import DUAL_RELIABILITY

    out: dict = {"floor": bench_floor(), "n": n, "duration": duration, "runs": {}}
    print(f"\n== approach 2's rounds, reliable against best effort: {n} v {n} lockstep, faithful ==")
    for reliability in DUAL_RELIABILITY:
        out["runs"].setdefault(reliability, {})["round_floor_ms"] = bench_round_floor(n, reliability=reliability)
    for _ in range(repeats):
        for reliability in DUAL_RELIABILITY:
            data = {**nvn_scenario(n, "dual_subgradient", duration), "dual": {"reliability": reliability}}
            code, summary, _ = graph_run(data, timeout=600, clock="lockstep")
            row = out["runs"][reliability]
            cpu = summary.get("cpu_per_frame_ms") or {}
            row.setdefault("steady_fps", []).append(summary.get("steady_fps"))
            row.setdefault("cpu_per_frame_ms", []).append(sum(cpu.values()) if cpu else None)
            row.setdefault("ok", []).append(
                code == 0 and summary.get("ended") == "completed" and not summary.get("fault_events")
            )
            print(
                f"  {reliability:>11}: {summary.get('steady_fps') or float('nan'):6.1f} frames/s, "
                f"{row['cpu_per_frame_ms'][-1] or float('nan'):6.1f} ms of CPU a frame; "
                f"bare round {row['round_floor_ms']:.3f} ms",
                flush=True,
            )
    return out


def bench_callbacks(n: int = 5, controller: str = "one_to_one", duration: float = 10.0) -> dict:
    """Issue 11's profile per callback: a lockstep run (faithful) and a realtime 20 Hz run
    (robust) of n v n with HERDING_CALLBACK_CPU, beside the round-trip floor of the same bench
    run. Per kind of process: each callback's CPU a frame (executor thread, summed over the
    processes of the kind; names with dog_k / sheep_j for any k, j) and calls a frame per
    process, the executor thread's total, and the process's whole CPU a frame from /proc
    (what is left is DDS's threads). A process's figures span its whole spin (start-up
    included), over the run's frames."""
    import re

    from herding_sim.launcher import process_kind

    out: dict = {"floor": bench_floor(), "n": n, "controller": controller}
    print(f"\n== where a frame's CPU goes, per callback: {n} v {n} {controller} ==")
    print(f"   (floor: a PoseStamped round trip {out['floor']['round_trip_p50_ms']:.2f} ms p50)")
    for clock, mode in (("lockstep", "faithful"), ("realtime", "robust")):
        data = nvn_scenario(n, controller, duration if clock == "lockstep" else 2 * duration)
        if mode == "robust":
            make_robust(data)
        with tempfile.TemporaryDirectory() as folder:
            os.environ["HERDING_CALLBACK_CPU"] = folder
            try:
                code, summary, _ = graph_run(data, timeout=600, clock=clock)
            finally:
                os.environ.pop("HERDING_CALLBACK_CPU", None)
            accounts = {f.name.split(".")[0]: json.loads(f.read_text()) for f in Path(folder).glob("*.callbacks.json")}
        frames = max(summary.get("frames", 0), 1)
        kinds: dict[str, dict] = {}
        for process, acc in accounts.items():
            k = kinds.setdefault(process_kind(process), {"processes": 0, "callbacks": {}, "thread_ms": 0.0})
            k["processes"] += 1
            for name, v in acc["callbacks"].items():
                name = re.sub(r"sheep_\d+", "sheep_j", re.sub(r"dog_\d+", "dog_k", name))
                c = k["callbacks"].setdefault(name, {"ms_per_frame": 0.0, "calls_per_frame": 0.0})
                c["ms_per_frame"] += v["cpu_ms"] / frames
                c["calls_per_frame"] += v["calls"] / frames
                k["thread_ms"] += v["cpu_ms"] / frames
        for name, ms in (summary.get("cpu_per_frame_ms") or {}).items():
            k = kinds.get(process_kind(name))
            if k is not None:
                k["process_ms"] = k.get("process_ms", 0.0) + ms
        for k in kinds.values():
            for c in k["callbacks"].values():
                c["calls_per_frame"] /= k["processes"]  # a process's calls, the CPU summed over the kind
        sim = summary.get("simulator", {})
        key = f"{n}v{n}/{controller}/{mode}/{clock}"
        out[key] = {
            "ok": code == 0,
            "clock": clock,
            "mode": mode,
            "frames": frames,
            "steady_fps": summary.get("steady_fps"),
            "faults": len(summary.get("fault_events", [])) + (sim.get("missing_commands") or 0),
            "kinds": kinds,
        }
        print(f"  {key}: {frames} frames" + ("" if code == 0 else " (did not complete)"))
        for kind, k in sorted(kinds.items()):
            print(
                f"    {kind:>9} x{k['processes']}: executor thread {k['thread_ms']:.2f} ms a frame of "
                f"{k.get('process_ms', float('nan')):.2f} (the process, /proc)"
            )
            top = sorted(k["callbacks"].items(), key=lambda kv: -kv[1]["ms_per_frame"])[:6]
            for name, c in top:
                print(f"      {c['ms_per_frame']:7.3f} ms a frame, {c['calls_per_frame']:5.2f} calls  {name}")
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "parts",
        nargs="*",
        help="core, graph, transport, callbacks, dual_qos, realtime, scale, sparse, live, predict, soak, sweep "
        "(default: core, graph)",
    )
    p.add_argument("--starts", type=int, default=200, help="sweep: seeded starts per way of running them")
    p.add_argument("--rounds", type=int, default=3, help="sweep: the pool and the cluster, this many times each")
    p.add_argument("--minutes", type=float, default=30.0, help="soak: minutes of wall time (realtime 20 Hz)")
    p.add_argument("--goal-every", type=float, default=120.0, help="soak: seconds between the herd's goal moves")
    p.add_argument("--soak-out", help="soak: keep the run's folder here")
    p.add_argument("--scale-sizes", default="20,50", help="n = m for the composed graph figures")
    p.add_argument("--controllers", default=",".join(CONTROLLERS), help="controllers of the realtime figures")
    p.add_argument("--compose", type=int, default=10, help="dogs per process in the scale figures")
    p.add_argument("--sizes", default="2,5,10,20,50", help="n = m for the core figures")
    p.add_argument("--graph-sizes", default="2,5,10", help="n = m for the graph figures")
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument(
        "--duration",
        type=float,
        default=10.0,
        help="simulated seconds per graph run (long enough for each process's CPU to be sampled while frames flow)",
    )
    p.add_argument(
        "--transport-duration",
        type=float,
        default=10.0,
        help="simulated seconds per transport run (long enough for the CPU to be sampled while frames flow)",
    )
    p.add_argument("--netns-duration", type=float, default=60.0, help="seconds of each realtime run across namespaces")
    p.add_argument("--out", default=str(ROOT / "bench" / "results.json"))
    a = p.parse_args()
    a.parts = a.parts or ["core", "graph"]
    parts = (
        "core",
        "graph",
        "transport",
        "callbacks",
        "dual_qos",
        "scale",
        "realtime",
        "sparse",
        "live",
        "predict",
        "soak",
        "sweep",
    )
    unknown = sorted(set(a.parts) - set(parts))
    if unknown:
        p.error(f"unknown part(s) {', '.join(unknown)}: choose from {', '.join(parts)}")
    results = {
        "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0], "platform": platform.platform()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    out_path = Path(a.out)
    if out_path.exists():
        results = {**json.loads(out_path.read_text()), **results}
    results["dates"] = results.get("dates", {}) | dict.fromkeys(a.parts, results["date"])  # when each part ran
    if "core" in a.parts:
        results["core"] = bench_core([int(x) for x in a.sizes.split(",")], a.repeats)
        results["solvers"] = bench_solvers([int(x) for x in a.sizes.split(",")], a.repeats)
    if "graph" in a.parts:
        results["graph"] = bench_graph([int(x) for x in a.graph_sizes.split(",")], CONTROLLERS, a.duration)
    if "transport" in a.parts:  # issue 11: where a frame's CPU goes, executor x pose transport
        results["transport"] = bench_transport(
            [int(x) for x in a.graph_sizes.split(",")], a.controllers.split(","), a.transport_duration
        )
    if "callbacks" in a.parts:  # issue 11: where a frame's CPU goes, per callback
        results["callbacks"] = bench_callbacks()
    if "dual_qos" in a.parts:  # issue 11: approach 2's rounds reliable against best effort
        results["dual_qos"] = bench_dual_qos()
    if "realtime" in a.parts:  # rows of other controllers from an earlier run are kept
        rt = bench_realtime([int(x) for x in a.graph_sizes.split(",")], a.controllers.split(","), 60.0)
        results["realtime"] = {**results.get("realtime", {}), **rt}
    if "scale" in a.parts:
        results["scale"] = bench_scale([int(x) for x in a.scale_sizes.split(",")], a.compose, 3.0)
    if "sparse" in a.parts:  # issue 12: approach 2 on sparse graphs, lossy links, hosts of their own
        sparse = {"floor": bench_floor()}
        sparse.update(bench_sparse_rounds())
        sparse.update(bench_sparse_loss())
        sparse.update(bench_sparse_radius())
        sparse.update(bench_sparse_netns(a.netns_duration))
        results["sparse"] = sparse
    if "live" in a.parts:
        results["live"] = bench_live()
    if "predict" in a.parts:  # issue 14: the predictive guard's step in the graph
        results["predict"] = bench_predict()
    if "soak" in a.parts:  # issue 36: a long run's memory, missed commands and bag
        from herding_research.soak import print_soak, run_soak

        results["soak"] = run_soak(a.minutes, a.goal_every, Path(a.soak_out) if a.soak_out else None)
        print_soak(results["soak"])
    if "sweep" in a.parts:  # issue 37: a sweep on a local Dask cluster against the pool it replaced
        from herding_research.bench_sweep import bench_sweep, print_sweep

        results["sweep"] = bench_sweep(a.starts, repeat=a.rounds)
        print_sweep(results["sweep"])
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwritten: {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
