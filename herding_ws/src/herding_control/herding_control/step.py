"""One frame's step of a dog, without rclpy: the positions it acts on, and what its status says
beside the command."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from herding_core.controllers import DogCommand
from herding_core.dynamics import SheepModel
from herding_core.herding import positions_seen
from herding_core.learn import NAMES
from herding_core.scenario import Scenario
from herding_ros.cdr import BARRIER_UNKNOWN, StatusFields
from herding_ros.frames import Frame
from herding_ros.topics import WORLD_FRAME


@dataclass
class StepContext:
    """What the status of one frame's command says beside the command itself."""

    frame: Frame
    started: float  # perf_counter when the frame arrived
    h_labels: list[str]
    h: list[float]
    stale_bodies: list[str] = field(default_factory=list)
    stopped_stale: bool = False
    external_nominals: list[str] = field(default_factory=list)  # whose nominal came from outside
    own_nominals: list[str] = field(default_factory=list)  # whose was to, had none fresh, took its own
    herd: tuple[list[float], list[float]] = ([], [])  # the learnt herd after this frame, and its std (learn.NAMES)

    def status(
        self,
        dog: str,
        s: Scenario,
        cmd: DogCommand,
        assigned: list[str],
        alive: list[str],
        events: list[str],
        neighbours: list[str],
    ) -> StatusFields:
        """The herding_msgs/DogStatus of this step's command ``cmd`` (its fields, for ``serialize_status``)."""
        return StatusFields(
            key=self.frame.key,
            frame_id=WORLD_FRAME,
            dog=dog,
            controller=s.controller,
            assigned_sheep=assigned,
            h_labels=self.h_labels,
            h=self.h,
            qp_status=int(cmd.status),
            qp_status_text=cmd.status.name.lower(),
            solve_time=time.perf_counter() - self.started,
            iterations=int(cmd.iterations),
            residual=float(cmd.residual),
            missed_rounds=int(cmd.missed_rounds),
            commanded_speed=float(np.hypot(*cmd.u)),
            saturated=cmd.saturated,
            mode=s.mode,
            slack=float(cmd.slack),
            stale_bodies=self.stale_bodies,
            stopped_stale=self.stopped_stale,
            alive_dogs=alive,
            events=events,
            barrier_met=BARRIER_UNKNOWN if cmd.barrier_met is None else int(cmd.barrier_met),
            neighbours=neighbours,
            graph_pieces=int(cmd.graph_pieces),
            external_nominals=self.external_nominals,
            own_nominals=self.own_nominals,
            herd_names=list(NAMES) if self.herd[0] else [],
            herd_estimate=self.herd[0],
            herd_std=self.herd[1],
        )


def frame_positions(
    frame: Frame, sheep: list[str], stale_timeout: float, model: SheepModel | None
) -> tuple[np.ndarray, np.ndarray, bool]:
    """x_S (m, 2) and x_D (n, 2) of a frame, and whether the dog stops: a pose older than
    ``stale_timeout`` stops it; below that a stale sheep is predicted by its model over its pose's
    age (``model`` None, before the first command: as it was seen), a stale dog is held."""
    m = len(sheep)
    x_S, x_D = frame.x[:m].copy(), frame.x[m:].copy()
    if not frame.stale:
        return x_S, x_D, False
    # the sheep's ages in order, then the stale dogs' (held: only their age counts, to stop)
    dogs = [a for n, a in frame.stale.items() if n not in set(sheep)]
    age = np.array([frame.stale.get(n, 0.0) for n in sheep] + dogs)
    return positions_seen(x_S, x_D, age, stale_timeout, model)
