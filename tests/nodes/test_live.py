"""The live view: a running graph over the Foxglove WebSocket protocol, read by a client written
here with the `websockets` library; the layout file; a busy port."""

import asyncio
import csv
import json
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_graph import isolated  # noqa: F401  (a fixture)

from conftest import SCENARIOS
from herding_core.scenario import load_scenario
from herding_sim.launcher import run_graph
from herding_sim.live import LAYOUT_TOPICS, LiveView, LiveViewError

ROOT = Path(__file__).resolve().parents[2]  # the repository
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client(threading.Thread):
    """Connects (retrying until the monitor serves), records the advertisement, subscribes to
    the scene and the status, and keeps every message until ``stop``."""

    def __init__(self, port: int):
        super().__init__(daemon=True)
        self.port, self.stop_at = port, None
        self.channels: dict[int, dict] = {}
        self.messages: list[tuple[str, int, bytes]] = []  # (topic, log time ns, payload)
        self.error: BaseException | None = None
        self.halt = threading.Event()

    def run(self) -> None:
        try:
            asyncio.run(self.main())
        except BaseException as e:  # reported by the test
            self.error = e

    async def main(self) -> None:
        import websockets

        deadline = time.monotonic() + 60
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=SUBPROTOCOLS)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            subscribed: dict[int, str] = {}
            while not self.halt.is_set():
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
                if isinstance(m, str):
                    d = json.loads(m)
                    if d["op"] == "advertise":
                        new = []
                        for c in d["channels"]:
                            self.channels[c["id"]] = c
                            if c["topic"] in LAYOUT_TOPICS:
                                sid = len(subscribed) + 1
                                subscribed[sid] = c["topic"]
                                new.append({"id": sid, "channelId": c["id"]})
                        if new:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif m[0] == 1:  # message data: opcode, subscription id, log time, payload
                    sid, t = struct.unpack_from("<IQ", m, 1)
                    self.messages.append((subscribed[sid], t, m[13:]))


def decoder(channel: dict):
    """A decoder built from the advertised ros2msg schema alone (so the schema itself is checked)."""
    from mcap_ros2._dynamic import generate_dynamic

    return generate_dynamic(channel["schemaName"], channel["schema"])[channel["schemaName"]]


@pytest.mark.ros  # starts DDS participants
def test_a_live_graph_serves_the_scene_and_the_status_as_recorded(tmp_path, isolated):  # noqa: F811
    """2 v 2 unicycles, realtime: the client sees /herding/markers and /herding/status with their
    ROS 2 schemas, and every body in every scene update where trajectory.csv has it that frame."""
    shutil.copy(SCENARIOS / "arena_dual_2v4.yaml", tmp_path)  # the overlay's base, beside it
    f = tmp_path / "scenario.yaml"
    f.write_text((SCENARIOS / "arena_robust_dual_2v4.yaml").read_text() + "duration: 4.0\nsnapshots: [0.0, 4.0]\n")
    s = load_scenario(f)
    port = free_port()
    client = Client(port)
    client.start()
    try:
        code, summary = run_graph(
            s,
            f,
            tmp_path / "out",
            clock="realtime",
            timeout=240,
            plots=False,
            extra_params={"monitor": {"live_port": port}},
        )
    finally:
        client.halt.set()
        client.join(10)
    assert client.error is None, client.error
    assert code == 0, summary.get("events")
    by_topic = {c["topic"]: c for c in client.channels.values()}
    assert by_topic["/herding/markers"]["schemaName"] == "visualization_msgs/msg/MarkerArray"
    assert by_topic["/herding/status"]["schemaName"] == "herding_msgs/msg/DogStatus"
    for c in by_topic.values():
        assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
    assert set(by_topic) == set(LAYOUT_TOPICS)  # by default only what the layout shows (live_all_topics: all)

    names = [b.name for b in s.sheep + s.dogs]
    rows = {}
    with (tmp_path / "out" / "trajectory.csv").open() as fh:
        for r in csv.DictReader(fh):
            rows[(round(float(r["t"]) * 1e9), r["body"])] = (float(r["x"]), float(r["y"]))
    markers = decoder(by_topic["/herding/markers"])
    scenes = [markers(p) for topic, _, p in client.messages if topic == "/herding/markers"]
    scenes = [sc for sc in scenes if any(mk.ns == "agents" for mk in sc.markers)]
    assert len(scenes) >= 5, f"{len(scenes)} scene updates in 4 s"
    checked = 0
    for sc in scenes:
        by_ns: dict[str, list] = {}
        for mk in sc.markers:
            by_ns.setdefault(mk.ns, []).append(mk)
        assert {"zones", "buffers", "goal", "agents", "trails", "headings", "velocities", "assignment"} <= set(by_ns)
        stamp = sc.markers[-1].header.stamp
        key = stamp.sec * 1_000_000_000 + stamp.nanosec
        for mk in by_ns["agents"]:
            want = rows.get((key, mk.text))
            if want is not None:
                assert abs(mk.pose.position.x - want[0]) < 1e-6 and abs(mk.pose.position.y - want[1]) < 1e-6
                checked += 1
        assert {mk.text for mk in by_ns["agents"]} == set(names)
    assert checked >= 5 * len(names)
    status = decoder(by_topic["/herding/status"])
    dogs = {status(p).dog for topic, _, p in client.messages if topic == "/herding/status"}
    assert dogs == {d.name for d in s.dogs}

    # the layout shipped in docs/ reads this run's bag: every topic it names is recorded there
    from mcap.reader import make_reader

    layout = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    text = json.dumps(layout)
    named = {t for t in LAYOUT_TOPICS if t in text}
    assert named == set(LAYOUT_TOPICS)
    with (tmp_path / "out" / "run.mcap").open("rb") as fh:
        recorded = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert named <= recorded
    assert set(layout["configById"]) >= {"3D!scene", "Plot!h", "Plot!speed", "Plot!status", "Plot!rounds"}


def test_a_busy_port_is_refused_with_its_number(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(LiveViewError, match=f"port {port}"):
            LiveView(port)
        r = subprocess.run(
            [sys.executable, "-m", "herding_sim.cli", "run", "paper_2v2", "--live", str(port), "--out", str(tmp_path)],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert r.returncode == 2 and f"port {port}" in r.stderr and "busy" in r.stderr
    assert not (tmp_path / "summary.json").exists()  # refused before anything ran


def test_the_shipped_layout_is_the_generated_one():
    """docs/foxglove_layout.json is `herd layout` of the default scenario (regenerate it so)."""
    r = subprocess.run([sys.executable, "-m", "herding_sim.cli", "layout"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())


def test_the_live_view_advertises_its_channels_to_a_client_that_connects_before_any_message():
    """The channels given to LiveView exist before its server starts: a client that connects at
    once is told of them and its subscription is taken, so it gets every message sent after it
    subscribed (foxglove-sdk refused a subscription to a channel made while the client was
    connected, "unknown channel", about 1 run in 12 of the graph test, and the client then had
    no scene at all)."""
    from herding_sim.monitor import MARKERS_TYPE

    port = free_port()
    live = LiveView(
        port, channels=[("/herding/markers", MARKERS_TYPE), ("/herding/status", "herding_msgs/msg/DogStatus")]
    )
    client = Client(port)
    client.start()
    try:
        deadline = time.monotonic() + 20
        while {c["topic"] for c in client.channels.values()} != set(LAYOUT_TOPICS):
            assert time.monotonic() < deadline, client.channels
            time.sleep(0.02)
        time.sleep(0.3)  # the subscription on its way
        for k in range(20):
            live.send("/herding/markers", MARKERS_TYPE, b"\x00\x01\x00\x00" + bytes(4), k)
        while len(client.messages) < 20:
            assert time.monotonic() < deadline, len(client.messages)
            time.sleep(0.02)
    finally:
        client.halt.set()
        client.join(10)
        live.close()
    assert client.error is None, client.error
    assert [t for _, t, _ in client.messages] == list(range(20))


def test_the_layout_of_a_herd_learnt_online_plots_every_learnt_parameter():
    from herding_core.learn import NAMES
    from herding_msgs.msg import DogStatus

    r = subprocess.run([sys.executable, "-m", "herding_sim.cli", "layout", "paper_3v3", "--learn"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    panels = json.loads(r.stdout)["configById"]
    series = panels["Plot!herd"]["paths"] + panels["Plot!goal"]["paths"]
    assert "herd_estimate" in DogStatus.get_fields_and_field_types()
    for s in series:  # each label is the parameter at that index of DogStatus.herd_estimate (learn.NAMES)
        assert s["value"].endswith(f".herd_estimate[{NAMES.index(s['label'])}]")
    assert sorted(s["label"] for s in series) == sorted(NAMES)
    plain = json.loads(subprocess.run([sys.executable, "-m", "herding_sim.cli", "layout", "paper_3v3"],
                                      capture_output=True, text=True, timeout=60).stdout)  # fmt: skip
    assert "Plot!herd" not in plain["configById"]
