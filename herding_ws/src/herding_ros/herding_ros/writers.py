"""Writers that do not belong: who else publishes a topic only one node should write.

Without DDS Security (these wheels' Fast DDS has none) any process on the domain may publish
/<dog>/velocity_setpoint or a mocap topic. The graph still says who writes what
(``get_publishers_info_by_topic``): a dog's setpoint belongs to the node that holds its
/<dog>/alive writer (its controller), a pose topic or the whole frames to one writer (the mocap
driver). ``WriterWatch`` names every other writer, once. Attributing a message to its writer
needs the writer's GID in the message info, which rclpy here does not give; the bridge instead
takes only setpoints that answer a frame it holds (unicycle_bridge.py). SROS2's access control
(a permissions file granting publish on /<dog>/velocity_setpoint to the dog's enclave only) is
what stops a writer that imitates the dog on a full install.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from herding_ros.topics import alive_topic, setpoint_topic


def node_path(info: Any) -> str:
    """A writer's node as ``/namespace/name``."""
    ns = info.node_namespace.rstrip("/")
    return f"{ns}/{info.node_name}"


class WriterWatch:
    """The writers of ``setpoints`` (dog names: their /<dog>/velocity_setpoint belongs to the
    node that writes /<dog>/alive) and of ``single`` (topics one writer writes)."""

    def __init__(self, node: Any, setpoints: Sequence[str] = (), single: Sequence[str] = ()) -> None:
        self.node = node
        self.setpoints = list(setpoints)
        self.single = list(single)
        self.reported: set[tuple[str, str]] = set()  # (topic, node) already named
        # dog -> the nodes seen writing its /<dog>/alive; topic -> the nodes seen writing it (kept once gone)
        self.owners: dict[str, set[str]] = {}

    def writers(self, topic: str) -> list[Any]:
        """The topic's writers whose node the graph already knows (an endpoint is seen before its
        node's name: such a writer is judged at a later look)."""
        return [i for i in self.node.get_publishers_info_by_topic(topic) if not i.node_name.startswith("_NODE_")]

    def check(self) -> list[tuple[str, str]]:
        """(topic, event) for each writer not seen before that does not belong."""
        out = []
        for dog in self.setpoints:
            topic = setpoint_topic(dog)
            own = self.owners.setdefault(dog, set())
            own.update(node_path(i) for i in self.writers(alive_topic(dog)))
            if not own:  # the dog's controller not seen yet: whose the setpoint is, is unknown
                continue
            for info in self.writers(topic):
                who = node_path(info)
                if who in own or (topic, who) in self.reported:
                    continue
                self.reported.add((topic, who))
                mine = ", ".join(sorted(own))
                out.append((topic, f"a writer that does not belong on {topic}: node {who} (the dog's own: {mine})"))
        for topic in self.single:
            seen = self.owners.setdefault(topic, set())  # every node seen writing it (a writer gone counts)
            seen.update(node_path(i) for i in self.writers(topic))
            writers = sorted(seen)
            if len(writers) > 1 and any((topic, w) not in self.reported for w in writers):
                self.reported.update((topic, w) for w in writers)
                out.append((topic, f"{len(writers)} writers on {topic}, which one should write: {', '.join(writers)}"))
        return out
