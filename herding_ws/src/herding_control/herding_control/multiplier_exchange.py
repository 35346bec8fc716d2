"""Approach 2 over topics: one dog's agent (the core's ``DualAgent`` or ``RelayAgent``) and
/herding/dual, for the dog node.

Per control step the dog publishes its rounds stamped with the frame, and moves on when the
agent says so: when it holds a round from every neighbour, or when they were silent for
``dual.round_timeout`` (it then sends its last rounds again). The agent decides everything; this
link only moves its messages and publishes the command once the agent has stopped.
"""

from __future__ import annotations

import time
from typing import Any

from herding_core.dual_agent import DualMessage
from herding_msgs.msg import DualMultipliers
from herding_ros.cdr import dual_message, header_and_name, parse_dual, sender_prefix, serialize_dual_message
from herding_ros.qos import QUIET_PUB, dual_qos
from herding_ros.subscriptions import all_matched
from herding_ros.topics import DUAL_TOPIC, WORLD_FRAME


class MultiplierExchange:
    def __init__(self, node: Any) -> None:
        """``node``: the DogNode (its controller, frame step, pacer, and publish/on_frame)."""
        self.node = node
        settings = node.scenario.dual
        qos = dual_qos(settings.reliability)
        self.pub = node.create_publisher(DualMultipliers, DUAL_TOPIC, qos, event_callbacks=QUIET_PUB)
        # Raw: one topic carries every dog's rounds, this dog's own included, known by their first
        # bytes after the stamp (``sender_prefix``: the frame_id and sender as serialize_dual writes
        # them); only a neighbour's are read.
        self.sub = node.create_subscription(DualMultipliers, DUAL_TOPIC, self.on_message, qos, raw=True)
        self.own = sender_prefix(WORLD_FRAME, node.name)
        self.dog_index = {d: r for r, d in enumerate(node.dogs)}
        self.round_started = 0.0  # when this dog last sent a round (round_timeout counts from it)
        self.published_key = -1  # control period of the last command published
        # The relay sends what is new once per batch the executor delivers (a guard condition runs
        # after the subscriptions ready with it), so that news from several neighbours goes out in
        # one message, not one each. Algorithm 1 sends only when a round is complete: it advances
        # at once and spares the wake-up that a guard costs.
        self.ready = node.create_guard_condition(self.advance) if settings.step == "relay" else None
        # A poll, not a watchdog reset by every round sent: rcl's timer reset wakes the executor,
        # an empty wake-up a round.
        node.create_timer(min(0.05, settings.round_timeout / 4), self.check_round_timeout)

    def agent(self) -> Any:
        return self.node.ctrl.controller.agent(self.node.k)

    def matched(self) -> bool:
        """Every other dog's reader of the rounds has matched, and every dog's writer: a round sent
        now reaches a dog that joins later, and a step does not wait for it."""
        n = len(self.node.dogs)
        return all_matched(self.node, self.pub, n) and self.sub.get_publisher_count() >= n

    def start(self, frame: Any, problem: Any) -> None:
        """The agent's step on this frame: its first messages, and the command if it is done at once."""
        dual, k = self.node.ctrl.controller, self.node.k
        self.send(dual.start(k, self.node.scenario.period(frame.t), problem))
        self.send(dual.agent(k).advance())
        self.finish()

    def send(self, messages: list[DualMessage]) -> None:
        if messages:
            self.round_started = time.monotonic()
        for d in messages:
            self.pub.publish(serialize_dual_message(self.node.step.frame.key, WORLD_FRAME, self.node.dogs, d))

    def on_message(self, raw: bytes) -> None:
        node = self.node
        if raw[12 : 12 + len(self.own)] == self.own or node.ctrl is None:
            return  # this dog's own round, back from the topic; or no frame yet
        msg = parse_dual(raw)
        if msg is None:
            head = header_and_name(raw)
            if head is not None:
                node.get_logger().warning(
                    f"malformed multiplier message from {head[1]}: dropped", throttle_duration_sec=1
                )
            return
        r = self.dog_index.get(msg.dog)
        if r is None or r == node.k or not node.ctrl.controller.adjacency[node.k, r]:
            return  # a stranger, or not a neighbour on the scenario's graph (comm_radius only removes edges)
        if node.drop_dual > 0 and node.drop_rng.random() < node.drop_dual:
            return  # fault injection: this message is lost
        sec, nanosec = divmod(msg.key, 1_000_000_000)
        message = dual_message(msg, r, node.scenario.period(sec + nanosec * 1e-9), self.dog_index)
        if message is None:
            node.get_logger().warning(f"malformed relay message from {msg.dog}: dropped", throttle_duration_sec=1.0)
            return
        agent = self.agent()
        agent.receive(message)
        if self.ready is not None:
            self.ready.trigger()
        else:
            self.advance()
        join = node.pacer.join(agent)
        if join is not None:
            node.on_frame(join)  # join the neighbours on the frame they are on

    def advance(self, timed_out: bool = False) -> None:
        """The rounds the messages received so far allow (a stopped agent may answer a neighbour
        still on its step), and the command once they end; ``timed_out``: the neighbours were
        silent for round_timeout (``DualAgent.advance``)."""
        if self.node.ctrl is None:
            return
        agent = self.agent()
        self.send(agent.advance(timed_out=timed_out))
        if agent.done:
            self.finish()

    def check_round_timeout(self) -> None:
        if self.node.ctrl is None:
            return
        if not self.agent().done and time.monotonic() - self.round_started > self.node.scenario.dual.round_timeout:
            self.advance(timed_out=True)

    def finish(self) -> None:
        """Publish the command once the agent has stopped on the current frame (once per frame)."""
        node = self.node
        agent, step = self.agent(), node.step
        if (
            agent.done
            and agent.result is not None  # not a step given up
            and step is not None
            and agent.key == node.scenario.period(step.frame.t)
            and self.published_key != agent.key
        ):
            self.published_key = agent.key
            node.publish(node.ctrl.controller.result_command(node.k, step.started))
            frame = node.pacer.after_step()
            if frame is not None:  # a frame came due during the rounds: act on it now
                node.on_frame(frame)
