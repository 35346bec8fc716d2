"""compose: several dog controllers (and their bridges) in one process, on one executor.

ROS 2 users run many robots' nodes on one computer this way (component composition); here it
is how the graph scales past what a process per dog allows on a 2-core machine. Each dog is
the same ``DogNode`` (and ``UnicycleBridge``) as in its own process, with its own node name and
parameters; only the process and the executor are shared.

    ros2 run herding_control compose --ros-args -p scenario:=arena.yaml -p dogs:=dog_0,dog_1 -p bridges:=true

Every other parameter given (``-p key:=value``) goes to every node of the process.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from herding_control.dog_node import DogNode
from herding_control.ros_common import HerdingNode, LauncherGoneError, ParameterError, declare, watch_parent
from herding_control.unicycle_bridge import UnicycleBridge


def build(host: Node) -> list[HerdingNode]:
    """The nodes the host's parameters ask for: a controller per dog of ``dogs``, and its bridge."""
    dogs = [d.strip() for d in declare(host, "dogs", "", "Dogs of this process, e.g. dog_0,dog_1.").split(",")]
    dogs = [d for d in dogs if d]
    if not dogs:
        raise ParameterError("parameter 'dogs': required (e.g. -p dogs:=dog_0,dog_1)")
    bridges = declare(host, "bridges", True, "Also run each dog's unicycle bridge here.")
    nodes: list[HerdingNode] = []
    for d in dogs:  # the process's -p parameters reach every node; each has its own name
        own = [Parameter("name", value=d), Parameter("colocated_dogs", value=dogs)]
        nodes.append(DogNode(f"{d}_controller", parameter_overrides=own))
        if bridges:
            nodes.append(UnicycleBridge(f"{d}_bridge", parameter_overrides=own))
    return nodes


def main() -> None:
    try:
        rclpy.init(args=sys.argv)
    except Exception as e:
        print(f"[FATAL] could not start: {e}", file=sys.stderr, flush=True)
        sys.exit(2)
    host = Node("compose")
    nodes: list[HerdingNode] = []
    code = 0
    executor = SingleThreadedExecutor()
    try:
        nodes = build(host)
        for n in nodes:
            executor.add_node(n)
        watch_parent(nodes[0])
        executor.spin()
    except ParameterError as e:
        print(f"[FATAL] {e}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException, LauncherGoneError):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down while the executor was building its wait set
    finally:
        for n in nodes:
            n.close()
            n.destroy_node()
        host.destroy_node()
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
