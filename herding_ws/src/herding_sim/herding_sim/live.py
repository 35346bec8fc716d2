"""The live view: a running graph served over the Foxglove WebSocket protocol (foxglove-sdk).

The monitor hands every message it records (already serialized, CDR) to ``LiveView.send``,
which forwards it on a channel of the same topic with the same ros2msg schema as run.mcap has.
So a Foxglove layout reads the live run and the recorded one alike (docs/foxglove_layout.json):
the scene is ``/herding/markers`` (zones, buffers, goal, bodies with heading, trails, who holds
whom, commanded velocities), the plots are fields of ``/herding/status``. Users connect Foxglove
to ``ws://HOST:PORT`` (default ``ws://localhost:8765``).

Also ``layout(scenario)``: that layout, with a plot series per dog and per (sheep, zone) row.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Sequence
from typing import Any

from herding_ros.topics import MARKERS_TOPIC, STATUS_TOPIC
from herding_sim.bag import message_definition

DEFAULT_PORT = 8765
LAYOUT_TOPICS = (MARKERS_TOPIC, STATUS_TOPIC)


class LiveViewError(RuntimeError):
    """The live view cannot serve (the port is busy or cannot be bound)."""


def check_port(host: str, port: int) -> None:
    """Raise LiveViewError naming the port when it cannot be bound on ``host`` now (or when
    foxglove-sdk is not installed)."""
    try:
        import foxglove  # noqa: F401
    except ImportError as e:
        raise LiveViewError("the live view needs foxglove-sdk (pip install foxglove-sdk)") from e
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError as e:
            raise LiveViewError(f"port {port} on {host} is busy or cannot be bound ({e.strerror})") from e


class LiveView:
    """A Foxglove WebSocket server that forwards serialized ROS 2 messages, topic by topic."""

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        host: str = "127.0.0.1",
        name: str = "herding",
        channels: Sequence[tuple[str, str]] = (),
    ):
        """``channels``: (topic, type name) of what will be served, made before the server starts.
        A channel made while a client is connected is advertised to it before the server can take
        its subscription (foxglove-sdk: "attempted to subscribe to unknown channel"), and that
        client then never gets its messages; channels made first are advertised on connect."""
        try:
            import foxglove
        except ImportError as e:
            raise LiveViewError("the live view needs foxglove-sdk (pip install foxglove-sdk)") from e

        self._foxglove = foxglove
        self._channels: dict[str, Any] = {}
        for topic, type_name in channels:
            self.channel(topic, type_name)
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port)
        except RuntimeError as e:  # the SDK's FoxgloveError: "Failed to bind port: ..."
            raise LiveViewError(f"port {port} on {host} is busy or cannot be bound ({e})") from e
        self.host, self.port = host, self.server.port
        self.sent = 0

    def channel(self, topic: str, type_name: str):
        if topic not in self._channels:
            fg = self._foxglove
            schema = fg.Schema(name=type_name, encoding="ros2msg", data=message_definition(type_name).encode())
            self._channels[topic] = fg.Channel(topic, schema=schema, message_encoding="cdr")
        return self._channels[topic]

    def send(self, topic: str, type_name: str, data: bytes, log_time_ns: int) -> None:
        """Forward one serialized message (nobody subscribed: the SDK drops it at no cost)."""
        self.channel(topic, type_name).log(data, log_time=log_time_ns)
        self.sent += 1

    def close(self) -> None:
        self.server.stop()


# --------------------------------------------------------------------------------------
# The layout (live and recorded alike)
# --------------------------------------------------------------------------------------


def _series(path: str, label: str) -> dict:
    return {"value": path, "enabled": True, "timestampMethod": "headerStamp", "label": label}


def _plot(title: str, series: list[dict]) -> dict:
    return {"title": title, "paths": series, "showLegend": True, "legendDisplay": "floating", "xAxisVal": "timestamp"}


def layout(dogs: Sequence[str], rows: Sequence[str], herd: bool = False) -> dict:
    """A Foxglove layout: the 3D scene (top view) beside plots of h per (sheep, zone), the dogs'
    commanded speeds, their QP status, and approach 2's rounds and residuals; with ``herd``
    (estimation.herd: online) also the learnt herd against time (DogStatus.herd_estimate: the
    gains, and the goal)."""
    status = LAYOUT_TOPICS[1]
    first = dogs[0] if dogs else "dog_0"
    panels = {
        "3D!scene": {
            "cameraState": {"distance": 8.0, "perspective": False, "phi": 0.0, "thetaOffset": 90.0},
            "followMode": "follow-none",
            "scene": {"enableStats": False},
            "topics": {LAYOUT_TOPICS[0]: {"visible": True}},
            "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "size": 10, "divisions": 20}},
        },
        "Plot!h": _plot(
            "h per (sheep, zone), eq. (3): a sheep is inside a zone's buffer below 0",
            [_series(f'{status}{{dog=="{first}"}}.h[{i}]', r) for i, r in enumerate(rows)],
        ),
        "Plot!speed": _plot(
            "commanded speed (m/s)", [_series(f'{status}{{dog=="{d}"}}.commanded_speed', d) for d in dogs]
        ),
        "Plot!status": _plot(
            "QP status (0 solved, 1 max_iter, 2 infeasible, 3 failed)",
            [_series(f'{status}{{dog=="{d}"}}.qp_status', d) for d in dogs],
        ),
        "Plot!rounds": _plot(
            "iterations / approach 2 rounds", [_series(f'{status}{{dog=="{d}"}}.iterations', d) for d in dogs]
        ),
        "Plot!residual": _plot("approach 2 residual", [_series(f'{status}{{dog=="{d}"}}.residual', d) for d in dogs]),
    }
    statuses: str | dict = "Plot!status"
    if herd:  # learn.NAMES: k_S, R_S, k_G, x_G, y_G, k_D
        learnt = f'{status}{{dog=="{first}"}}.herd_estimate'
        panels["Plot!herd"] = _plot(
            f"the herd as {first} learnt it: eq. (1)'s gains (herd.png: with +-2 std and the truth)",
            [_series(f"{learnt}[{j}]", name) for j, name in ((0, "k_S"), (1, "R_S"), (2, "k_G"), (5, "k_D"))],
        )
        panels["Plot!goal"] = _plot(
            "the herd's goal as learnt (m)", [_series(f"{learnt}[{j}]", name) for j, name in ((3, "x_G"), (4, "y_G"))]
        )
        statuses = {
            "direction": "row",
            "first": "Plot!status",
            "second": {"direction": "row", "first": "Plot!herd", "second": "Plot!goal"},
        }
    return {
        "configById": panels,
        "globalVariables": {},
        "userNodes": {},
        "layout": {
            "direction": "row",
            "first": "3D!scene",
            "second": {
                "direction": "column",
                "first": {"direction": "column", "first": "Plot!h", "second": "Plot!speed"},
                "second": {
                    "direction": "column",
                    "first": statuses,
                    "second": {"direction": "row", "first": "Plot!rounds", "second": "Plot!residual"},
                },
            },
            "splitPercentage": 55,
        },
    }


def layout_text(dogs: Sequence[str], rows: Sequence[str], herd: bool = False) -> str:
    return json.dumps(layout(dogs, rows, herd), indent=2) + "\n"
