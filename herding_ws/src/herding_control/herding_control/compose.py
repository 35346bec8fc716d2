"""compose: several dog controllers (and their bridges) in one process, on one executor.

ROS 2 users run many robots' nodes on one computer this way (component composition); here it
is how the graph scales past what a process per dog allows on a 2-core machine. Each dog is
the same ``DogNode`` (and ``UnicycleBridge``) as in its own process, with its own node name and
parameters; only the process and the executor are shared.

    ros2 run herding_control compose --ros-args -p scenario:=arena.yaml -p dogs:=dog_0,dog_1 -p bridges:=true

Every other parameter given (``-p key:=value``) goes to every node of the process.
"""

from __future__ import annotations

from rclpy.parameter import Parameter

from herding_control.dog_node import DogNode
from herding_control.dog_params import COMPOSE
from herding_control.unicycle_bridge import UnicycleBridge
from herding_ros.node_runtime import HerdingNode, run_node
from herding_ros.params import ParameterError, declare_table


def build() -> list[HerdingNode]:
    """The process's nodes: the host (its parameters ``dogs`` and ``bridges``), a controller per
    dog of ``dogs``, and its bridge."""
    host = HerdingNode("compose")
    p = declare_table(host, COMPOSE)
    dogs = [d.strip() for d in p["dogs"].split(",") if d.strip()]
    if not dogs:
        raise ParameterError("parameter 'dogs': required (e.g. -p dogs:=dog_0,dog_1)")
    bridges = p["bridges"]
    nodes: list[HerdingNode] = [host]
    for d in dogs:  # the process's -p parameters reach every node; each has its own name
        own = [Parameter("name", value=d), Parameter("colocated_dogs", value=dogs)]
        nodes.append(DogNode(f"{d}_controller", parameter_overrides=own))
        if bridges:  # its own dog's pose from the per-body topic, as a bridge in its own process
            nodes.append(UnicycleBridge(f"{d}_bridge", parameter_overrides=[*own, Parameter("frame_topic", value="")]))
    return nodes


def main() -> None:
    run_node(build)


if __name__ == "__main__":
    main()
